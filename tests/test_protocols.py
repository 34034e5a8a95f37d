"""The real-corpus protocols (`stnet.protocols`) on sequences the simulator writes in the AV16.3 layout under
the protocol's own names, audio lags and frame ranges (only the first frames of each range: shorter
data), and on a CAV3D-layout fixture."""

from __future__ import annotations

import math

import numpy as np
import pytest
import soundfile as sf
import torch
from scipy.io import savemat

from avgeom.formats.cav3d import Cav3dCamera, write_cav3d_camera, write_cav3d_mics
from stnet.data.av163.tables import LAG_FRAMES, TIMECODE_LAG_FRAMES, start_end
from stnet.model import STNet
from stnet.paper_results import PUBLISHED
from stnet.protocols import (
    IncompleteCorpusError,
    evaluate_protocol,
    open_protocol,
    protocol_tables,
    read_session_shift,
    shifted_rig,
)
from stnet.sim import simulate

SHIFT = {"cam1": (1.5, -0.75), "cam2": (0.25, 0.5), "cam3": (-1.0, 2.0)}
FRAMES = 6  # frames of each protocol range kept (--max-frames)


def _write_shift(path, shifts: dict) -> None:
    cams = np.zeros((1, len(shifts)), dtype=[("delta_x", "O"), ("delta_y", "O")])
    for i, (dx, dy) in enumerate(shifts.values()):
        cams[0, i] = (dx, dy)
    savemat(path, {"shift": {"cam": cams}})


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """seq08-1p-0100 (cam1) and seq30-2p-1101 (cam3), each just long enough for its range's first
    frames, video starting at the paper's lag after the audio; session 10's shift file (seq08)."""
    root = tmp_path_factory.mktemp("corpus")
    for scenario, name, cam, lag in (("sot-sit", "seq08-1p-0100", "cam1", LAG_FRAMES["seq08"][0]),
                                     ("mot-sit", "seq30-2p-1101", "cam3", TIMECODE_LAG_FRAMES["seq30"][2])):
        first, _ = start_end(name, cam)
        duration = (lag + first + FRAMES + 1) / 25
        simulate(scenario, 1, root, duration, cameras=[cam], video_offsets={cam: lag}, name=name, workers=1,
                 progress=False)
    _write_shift(root / "session10_shift.mat", SHIFT)
    return root


def test_incomplete_corpus_names_every_missing_sequence_file_and_frame(corpus):
    with pytest.raises(IncompleteCorpusError) as err:
        open_protocol("av16.3-sot", corpus)
    problems = "\n".join(err.value.problems)
    assert "seq11-1p-0100: no folder" in problems and "seq12-1p-0100: no folder" in problems
    assert "seq08-1p-0100 cam2: no seq08-1p-0100_timings_cam2" in problems
    assert "seq08-1p-0100 cam1:" in problems and "frames 34..515" in problems  # the data is shorter
    assert len(err.value.problems) == 5 and "av16.3-sot" in str(err.value)
    with pytest.raises(IncompleteCorpusError, match="seq24-2p-0111: no folder"):
        open_protocol("av16.3-mot", corpus, cameras=["cam3"], max_frames=FRAMES)
    with pytest.raises(ValueError, match="sequences"):
        open_protocol("av16.3-sot", corpus, sequences=["seq99"])


def test_view_has_the_paper_range_lag_and_session_shift(corpus):
    (view,) = open_protocol("av16.3-sot", corpus, sequences=["seq08"], cameras=["cam1"], max_frames=FRAMES)
    first, _ = start_end("seq08", "cam1")  # 0-based first tracked frame: 33
    assert view.ranges == {"cam1": (first - 1, first + FRAMES - 1)}  # the template frame, then FRAMES frames
    times = view.frame_times("cam1")
    np.testing.assert_allclose(times, (LAG_FRAMES["seq08"][0] + np.arange(first - 1, first + FRAMES)) / 25)
    assert np.array_equal(view.frame("cam1", 0), view.base.frame("cam1", first - 1))
    box = view.truth("cam1")["person1"].face_box
    assert box.shape == (FRAMES + 1, 4) and np.isfinite(box[0]).all()
    # session 10's shift moves the principal point: projections move by exactly (dx, dy)
    plain, shifted = view.base.rig.cameras["cam1"], view.rig.cameras["cam1"]
    assert view.info["session_shift"].endswith("session10_shift.mat") and not view.info["protocol_notes"]
    point = torch.tensor([[0.2, 0.1, 0.8]], dtype=torch.float64)
    from avgeom import load_rig

    np.testing.assert_allclose((shifted.project(point) - load_rig("av16.3").cameras["cam1"].project(point)).numpy(),
                               [SHIFT["cam1"]], atol=1e-9)
    assert plain is shifted  # the reader was given the shifted rig


def test_session_shift_round_trip(tmp_path, rig):
    _write_shift(tmp_path / "s.mat", SHIFT)
    assert read_session_shift(tmp_path / "s.mat") == SHIFT
    moved = shifted_rig(rig, {"cam2": (2.0, -3.0)})
    uv = torch.tensor([[100.0, 80.0]], dtype=torch.float64)
    d = torch.tensor([2.5], dtype=torch.float64)
    np.testing.assert_allclose(moved.cameras["cam2"].backproject(uv + torch.tensor([2.0, -3.0]), d).numpy(),
                               rig.cameras["cam2"].backproject(uv, d).numpy(), atol=1e-9)
    (tmp_path / "bad.mat").write_bytes(b"not a mat file")
    with pytest.raises(ValueError, match=r"bad\.mat"):
        read_session_shift(tmp_path / "bad.mat")


def test_scores_and_tables_beside_the_paper(corpus):
    torch.manual_seed(0)
    model = STNet("lite")
    sot = open_protocol("av16.3-sot", corpus, sequences=["seq08"], cameras=["cam1"], max_frames=FRAMES)
    mot = open_protocol("av16.3-mot", corpus, sequences=["seq30-2p-1101"], cameras=["cam3"], max_frames=FRAMES)
    rows = evaluate_protocol("av16.3-sot", sot, model, ("stnet", "ao"), progress=False)
    assert [(r["method"], r["kind"], r["frames"]) for r in rows] == [("stnet", "SOT", FRAMES), ("ao", "SOT", FRAMES)]
    assert all(math.isfinite(r["mae_px"]) and math.isfinite(r["mae_3d_m"]) for r in rows)
    md = protocol_tables("av16.3-sot", rows, complete=False)
    paper = PUBLISHED["av16.3-sot"]["SOT"]["rows"][("seq08", "cam1")]
    line = next(x for x in md.splitlines() if x.startswith("| seq08-1p-0100 | cam1 |") and "3.33" in x)
    cells = [c.strip() for c in line.split("|")[3:-1]]
    assert cells[1] == f"{paper['STNet']['mae_px']:.2f}" and cells[3] == f"{paper['AO']['mae_px']:.2f}"
    assert "### SOT: 3D MAE (m)" in md and "MPT (paper)" in md and "mean of the paper's per-row numbers" in md
    rows = evaluate_protocol("av16.3-mot", mot, model, ("stnet",), progress=False)
    assert rows[0]["kind"] == "MOT" and rows[0]["persons"] == 2
    md = protocol_tables("av16.3-mot", rows, complete=True)
    assert "### MOT: MOTA (%)" in md and "| 84.10 |" in md  # the paper's printed average
    assert "99.42" in md  # the paper's seq30 cam3 MOTA


# --- CAV3D --------------------------------------------------------------------------------------------------

FS, FPS = 96000, 15


def _cav3d(root) -> None:
    R = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # looking along +y
    centre = np.array([2.4, 0.5, 1.2])
    K = np.array([[800.0, 0, 511.5], [0, 800.0, 383.5], [0, 0, 1]])
    for name in ("C5SOT", "C5MOT"):
        write_cav3d_camera(root / f"{name}.mat", Cav3dCamera(R, -R @ centre, K, np.zeros(5), (768, 1024)))
    angles = np.arange(8) * np.pi / 4
    write_cav3d_mics(root / "MA0_pos.mat", centre + np.c_[0.1 * np.cos(angles), 0.1 * np.sin(angles), np.full(8, -0.5)])
    (root / "CAV3D_AVsync_content.txt").write_text("14 1 8 0 0.5 1.5 0 3 7\n")
    (root / "seq14" / "cam5").mkdir(parents=True)
    v, u = np.mgrid[0:768, 0:1024]
    for n in range(1, 9):
        image = np.stack([u % 64 * 3, v % 48 * 4, (u + v + 8 * n) % 255], -1).astype(np.uint8)
        import cv2

        cv2.imwrite(str(root / "seq14" / "cam5" / f"{n:06d}.jpg"), image)
    sf.write(root / "seq14" / "seq14_MA0.wav", np.zeros((FS, 8), dtype=np.float32), FS, subtype="PCM_24")
    mouths = centre + np.array([0.0, 2.0, 0.0]) + np.arange(10)[:, None] * np.array([0.01, 0.0, 0.0])
    (root / "seq14" / "seq14_id1.3dmouthgt").write_text(
        "".join(f"{r} {r / FPS:.4f} {x!r} {y!r} {z!r}\n" for r, (x, y, z) in enumerate(mouths.tolist(), 1)))


def test_cav3d_protocol_tracked_range_and_face_boxes_from_the_mouth(tmp_path):
    _cav3d(tmp_path)
    with pytest.raises(IncompleteCorpusError) as err:
        open_protocol("cav3d", tmp_path)
    assert len(err.value.problems) == 10 and any(p.startswith("seq26:") for p in err.value.problems)
    (view,) = open_protocol("cav3d", tmp_path, sequences=["seq14"])
    assert view.ranges == {"cam5": (1, 6)}  # frames 3..7 tracked (indices 2..6), frame 2 the template
    gt = view.truth("cam5")["person1"]
    x, y, w, h = gt.face_box[0]
    np.testing.assert_allclose([x + w / 2, y + h / 2], gt.mouth2d[0])
    np.testing.assert_allclose([w, h], [800 * 0.15 / 2.0, 800 * 0.20 / 2.0])  # at 2 m depth
    rows = evaluate_protocol("cav3d", [view], None, ("csrt",), progress=False)
    assert rows[0]["kind"] == "SOT" and rows[0]["frames"] == 5 and math.isfinite(rows[0]["mae_px"])
    with pytest.raises(ValueError, match="--methods csrt"):
        evaluate_protocol("cav3d", [view], None, ("stnet", "csrt"), progress=False)


def test_eval_command_runs_a_protocol_and_refuses_an_incomplete_corpus(corpus, tmp_path, capsys):
    from stnet.commands import main
    from stnet.strict_json import loads_strict

    out = tmp_path / "out"
    assert main(["eval", "--data", str(corpus), "--protocol", "av16.3-sot", "--sequences", "seq08", "--cameras",
                 "cam1", "--max-frames", "3", "--methods", "stnet", "--out", str(out), "--json"]) == 0
    doc = loads_strict((out / "results.json").read_text())
    assert doc["protocol"] == "av16.3-sot" and not doc["complete"] and doc["rows"][0]["frames"] == 3
    assert doc["session_shifts"] and "stnet" in doc["methods"]
    md = (out / "results.md").read_text()
    assert "STNet (paper)" in md and "3.33" in md  # the paper's seq08 cam1 STNet MAE beside ours
    assert "- `stnet`:" in md
    capsys.readouterr()
    assert main(["eval", "--data", str(corpus), "--protocol", "av16.3-mot", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "seq24-2p-0111: no folder" in err and "seq25-2p-0111: no folder" in err
    assert main(["eval", "--protocol", "av16.3-sot", "--out", str(tmp_path / "y")]) == 2
    assert "--data" in capsys.readouterr().err
