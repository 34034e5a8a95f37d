"""`stnet eval` pieces and the baselines on the tiny blob sequence, with a random lite model."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from _scenes import CAM, BlobSequence

from stnet.evaluate import METHODS, evaluate, ground_truth, tables
from stnet.model import STNet


@pytest.fixture(scope="module")
def rows(rig):
    torch.manual_seed(0)
    return evaluate([BlobSequence(rig, frames=16, offset=0.4)], STNet("lite"), [CAM], METHODS, progress=False)


def test_every_method_is_scored(rows):
    assert [r["method"] for r in rows] == list(METHODS)
    for r in rows:
        assert r["persons"] == 2 and math.isfinite(r["mae_px"]) and math.isfinite(r["mota"])
        assert r["fp"] + r["fn"] >= 0 and r["mota"] <= 100
    csrt = next(r for r in rows if r["method"] == "csrt")
    assert csrt["mae_px"] < 10  # a textured blob on a gradient: CSRT follows it
    for audio_only in ("ao", "gcf"):  # one estimate per frame: no identity to fix
        assert math.isnan(next(r for r in rows if r["method"] == audio_only)["mota_paper"])
    assert 0 <= csrt["acc"] <= 100 and csrt["acc"] > 50


def test_ground_truth_is_face_centre_where_visible(rig):
    seq = BlobSequence(rig, frames=4)
    truth = ground_truth(seq, CAM)
    assert truth.persons == ["person1", "person2"]
    np.testing.assert_allclose(truth.uv[:, 0], seq.centres[:, 0])
    np.testing.assert_allclose(truth.diagonal, np.hypot(28, 28))  # blob boxes are 2 x 14 px squares


def test_tables_have_mot_section_and_averages(rows):
    md = tables(rows)
    assert "### MOT" in md and "**average**" in md and "stnet MOTA" in md and "csrt MAE px" in md and "gcf MOTA" in md
