"""Per-condition scores of `stnet eval` (inside / outside each condition's windows), sequence folders as
sources, `--quick`, and strict JSON."""

from __future__ import annotations

import numpy as np
import pytest

from stnet.commands import main
from stnet.condition_tables import condition_scores, condition_tables, masked, view_labels
from stnet.data.view import SequenceView
from stnet.evaluate import ground_truth
from stnet.sim import simulate
from stnet.sim.labels import format_conditions, labels_from_rows
from stnet.strict_json import loads_strict
from stnet.tracks import Track
from tests._scenes import CAM, BlobSequence

DARK = tuple(range(5, 10))


def _labelled_blobs(rig, tmp_path):
    """Blobs with a stored conditions table: person1 in the dark on frames 5-9 (phase on)."""
    seq = BlobSequence(rig, frames=16)
    labels = labels_from_rows([(f, CAM, "person1", "dark", "vision", "on") for f in DARK])
    (tmp_path / f"{seq.name}_conditions.csv").write_text(format_conditions(labels))
    seq.info = {"folder": str(tmp_path)}
    return seq


def _tracks(seq, miss_px: float) -> list[Track]:
    """Exact tracks of both blobs, person1's `miss_px` off in u on the dark frames."""
    frames = np.arange(len(seq.times))
    tracks = []
    for k in range(2):
        uv = seq.centres[:, k].copy()
        if k == 0:
            uv[list(DARK), 0] += miss_px
        tracks.append(Track(f"person{k + 1}", frames, seq.times, uv))
    return tracks


def test_masked_truth_keeps_only_the_chosen_instances(rig):
    truth = ground_truth(BlobSequence(rig, frames=6), CAM)
    keep = np.zeros(truth.diagonal.shape, dtype=bool)
    keep[2, 1] = True
    m = masked(truth, keep)
    assert np.isfinite(m.uv).all(-1).tolist() == keep.tolist()
    assert np.isfinite(m.diagonal).tolist() == keep.tolist()
    np.testing.assert_array_equal(m.uv[2, 1], truth.uv[2, 1])


def test_scores_inside_and_outside_the_windows(rig, tmp_path):
    seq = _labelled_blobs(rig, tmp_path)
    labels = view_labels(seq, CAM)
    assert labels.frame.tolist() == list(DARK)
    rows = condition_scores(seq, CAM, _tracks(seq, 40.0), "m", ground_truth(seq, CAM), labels)
    inside, outside = rows
    assert (inside["condition"], inside["modality"], inside["window"]) == ("dark", "vision", "inside")
    assert inside["instances"] == len(DARK) and outside["instances"] == 2 * 16 - len(DARK)
    assert inside["mae_px"] == pytest.approx(40.0) and outside["mae_px"] == pytest.approx(0.0)
    assert inside["acc"] == 0.0 and outside["acc"] == 100.0
    assert inside["mota"] == pytest.approx(-100.0)  # 40 px is beyond the 30.7 px gate: FP + FN per frame
    assert outside["mota"] == pytest.approx(100.0) and outside["ids"] == 0
    md = condition_tables(rows)
    assert "### dark (vision), MOT: 1 views" in md
    assert "| m | 40.00 | 0.000 | -100.00 | 100.00 | 0 | 0 | 5 |" in md
    # the summary: inside MAE per method, the mean over views (a second view of another method at 10 px)
    other = [dict(r, sequence="b", method="n", mae_px=10.0 if r["window"] == "inside" else 3.0) for r in rows]
    two = [dict(r, sequence="b", mae_px=20.0) for r in rows]
    summary = condition_tables(rows + other + two).split("### ")[0]
    assert "| condition | modality | views | m | n |" in summary
    assert "| dark | vision | 2 | 30.00 | 10.00 |" in summary


def test_labels_follow_a_view_of_the_frames(rig, tmp_path):
    seq = _labelled_blobs(rig, tmp_path)
    view = SequenceView(seq, {CAM: (7, 15)})
    assert view_labels(view, CAM).frame.tolist() == [0, 1, 2]  # frames 7, 8, 9 of the sequence
    assert len(view_labels(BlobSequence(rig, frames=4), CAM)) == 0  # no folder, no labels


@pytest.fixture(scope="module")
def dark_scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("scenes")
    simulate("sot-sit", 3, root / "set", 4.0, cameras=[CAM], conditions=("dark",), workers=1, progress=False)
    return root


def test_eval_takes_folders_and_writes_condition_tables(dark_scene, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["eval", str(dark_scene), "--methods", "csrt,pf", "--out", str(out)]) == 0  # a folder of sequences
    result = loads_strict((out / "results.json").read_text())  # strict JSON: null, never NaN
    assert {r["method"] for r in result["rows"]} == {"csrt", "pf"}
    windows = {(r["method"], r["condition"], r["window"]) for r in result["conditions"]}
    assert windows == {(m, "dark", w) for m in ("csrt", "pf") for w in ("inside", "outside")}
    md = (out / "results.md").read_text()
    assert "### SOT" in md and "### dark (vision), SOT: 1 views" in md
    quick = tmp_path / "quick"
    one = dark_scene / "set" / "sot-sit-s3"  # a sequence folder
    assert main(["eval", str(one), "--methods", "pf", "--quick", "--out", str(quick)]) == 0
    (row,) = loads_strict((quick / "results.json").read_text())["rows"]
    assert row["sequence"] == "sot-sit-s3"
    capsys.readouterr()
    assert main(["eval", str(tmp_path / "nowhere"), "--methods", "pf", "--out", str(quick)]) == 2
    assert "neither a split name nor a folder" in capsys.readouterr().err

    # --merge: the later file's row replaces the earlier one's for the same view and method, with its conditions
    merged = tmp_path / "merged"
    assert main(["eval", "--merge", str(out), str(quick / "results.json"), "--out", str(merged), "--json"]) == 0
    full = loads_strict((out / "results.json").read_text())
    doc = loads_strict((merged / "results.json").read_text())
    by_method = {r["method"]: r for r in doc["rows"]}
    assert len(doc["rows"]) == 2 and by_method["pf"] == row
    assert by_method["csrt"] == next(r for r in full["rows"] if r["method"] == "csrt")
    quick_conditions = loads_strict((quick / "results.json").read_text())["conditions"]
    assert [c for c in doc["conditions"] if c["method"] == "pf"] == quick_conditions
    assert [c for c in doc["conditions"] if c["method"] == "csrt"] == [
        c for c in full["conditions"] if c["method"] == "csrt"]
    assert "### dark (vision), SOT: 1 views" in (merged / "results.md").read_text()
    capsys.readouterr()
    (tmp_path / "notes.json").write_text('{"rows": 3}')
    assert main(["eval", "--merge", str(tmp_path / "notes.json"), "--out", str(tmp_path / "m2")]) == 2
    assert "notes.json holds no score rows" in capsys.readouterr().err and not (tmp_path / "m2").exists()
    assert main(["eval", str(one), "--merge", str(out), "--out", str(tmp_path / "m3")]) == 2
    assert "give no SOURCE" in capsys.readouterr().err
