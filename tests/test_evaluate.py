"""`stnet eval` pieces: scores of hand-made tracks, every method on the tiny blob sequence with a random
lite model, and the tables."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from stnet.evaluate import METHODS, evaluate, ground_truth, score, tables
from stnet.model import STNet
from stnet.tracks import Track
from tests._scenes import CAM, RADIUS, BlobSequence


@pytest.fixture(scope="module")
def rows(rig):
    torch.manual_seed(0)
    return evaluate([BlobSequence(rig, frames=16, offset=0.4)], STNet("lite"), [CAM], METHODS, progress=False)


def test_every_method_is_scored(rows, rig):
    assert [r["method"] for r in rows] == list(METHODS)
    instances = int(np.isfinite(ground_truth(BlobSequence(rig, frames=16, offset=0.4), CAM).uv).all(-1).sum())
    assert instances == 2 * 16
    for r in rows:
        assert r["persons"] == 2 and math.isfinite(r["mae_px"])
        assert r["mota"] == pytest.approx(100 * (1 - (r["fp"] + r["fn"] + r["ids"]) / instances))  # CLEAR's MOTA
    csrt = next(r for r in rows if r["method"] == "csrt")
    assert csrt["mae_px"] < 10  # a textured blob on a gradient: CSRT follows it
    for audio_only in ("ao", "gcf"):  # one estimate per frame: no identity to fix
        assert math.isnan(next(r for r in rows if r["method"] == audio_only)["mota_paper"])
    assert 50 < csrt["acc"] <= 100


def test_ground_truth_is_face_centre_where_visible(rig):
    seq = BlobSequence(rig, frames=4)
    truth = ground_truth(seq, CAM)
    assert truth.persons == ["person1", "person2"]
    np.testing.assert_allclose(truth.uv[:, 0], seq.centres[:, 0])
    np.testing.assert_allclose(truth.diagonal, np.hypot(28, 28))  # blob boxes are 2 x 14 px squares


def _tracks(seq: BlobSequence, shifts: dict[str, tuple[float, float]]) -> list[Track]:
    """One track per person at its blob centre (the face-box centre), moved by `shifts` px."""
    n = len(seq.times)
    return [Track(f"person{p + 1}", np.arange(n), seq.times,
                  seq.centres[:, p] + np.asarray(shifts.get(f"person{p + 1}", (0.0, 0.0))))
            for p in range(seq.centres.shape[1])]


def test_scores_of_hand_made_tracks(rig):
    """Exact, 5 px off (within the gate) and 100 px off (beyond it: a miss and a false positive per frame)."""
    seq = BlobSequence(rig, frames=6)
    gate = math.hypot(360, 288) / 15  # the paper's gate: 30.7 px for AV16.3's 360 x 288 images
    half_diagonal = math.hypot(2 * RADIUS, 2 * RADIUS) / 2  # 19.8 px: ACC's threshold
    assert 5 < half_diagonal < 100 and 5 < gate < 100

    exact = score(seq, CAM, _tracks(seq, {}), "exact")
    assert (exact["mae_px"], exact["mota"], exact["motp_px"], exact["acc"]) == (0, 100, 0, 100)
    assert (exact["fp"], exact["fn"], exact["ids"]) == (0, 0, 0) and exact["mota_paper"] == 100
    assert math.isnan(exact["mae_3d_m"])  # the blobs have no 3D ground truth

    near = score(seq, CAM, _tracks(seq, {"person1": (3.0, 4.0)}), "near")
    assert near["mae_px"] == pytest.approx(2.5) and near["motp_px"] == pytest.approx(2.5)  # (5 + 0) / 2
    assert (near["mota"], near["acc"]) == (100, 100)

    far = score(seq, CAM, _tracks(seq, {"person2": (100.0, 0.0)}), "far")
    assert far["mae_px"] == pytest.approx(50) and far["acc"] == pytest.approx(50)
    assert (far["fp"], far["fn"], far["ids"]) == (6, 6, 0)
    assert far["mota"] == pytest.approx(0) and far["motp_px"] == pytest.approx(0)  # 12 errors, 12 instances


def test_tables_by_hand():
    """Two MOT sequences (one method missing on one) and one SOT sequence, against the tables written out."""
    rows = [
        {"sequence": "s1", "camera": "cam1", "method": "a", "persons": 2, "mae_px": 10.0, "mota": 50.0, "motp_px": 4.0},
        {"sequence": "s2", "camera": "cam1", "method": "a", "persons": 2, "mae_px": 20.0, "mota": 70.0, "motp_px": 6.0},
        {"sequence": "s1", "camera": "cam1", "method": "b", "persons": 2, "mae_px": 1.0, "mota": 90.0, "motp_px": 0.5},
        {"sequence": "s3", "camera": "cam2", "method": "a", "persons": 1, "mae_px": 3.0, "mae_3d_m": 0.25,
         "acc": 80.0},
    ]
    assert tables(rows) == "\n".join([
        "### SOT",
        "",
        "| sequence | camera | a MAE px | a 3D m | a ACC % | b MAE px | b 3D m | b ACC % |",
        "|---|---|---|---|---|---|---|---|",
        "| s3 | cam2 | 3.00 | 0.250 | 80.00 | – | – | – |",
        "| **average** | | 3.00 | 0.250 | 80.00 | – | – | – |",
        "",
        "### MOT",
        "",
        "| sequence | camera | a MAE px | a MOTA | a MOTP px | b MAE px | b MOTA | b MOTP px |",
        "|---|---|---|---|---|---|---|---|",
        "| s1 | cam1 | 10.00 | 50.00 | 4.00 | 1.00 | 90.00 | 0.500 |",
        "| s2 | cam1 | 20.00 | 70.00 | 6.00 | – | – | – |",
        "| **average** | | 15.00 | 60.00 | 5.00 | 1.00 | 90.00 | 0.500 |",
        "",
    ])
