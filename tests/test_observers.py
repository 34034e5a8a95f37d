"""Pluggable visual observers (`stnet.observers`), the tracker with an external observer, and the
calibrated thresholds (`stnet.calibration`, `stnet calibrate`)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from stnet.calibration import Calibration, calibrate, lower_tail_threshold, save_calibrated
from stnet.commands import main
from stnet.commands.demo import verdict
from stnet.model import PAPER_THRESHOLDS, STNet, Thresholds, load_checkpoint, save_checkpoint
from stnet.model.checkpoint import CheckpointError
from stnet.model.presets import LITE
from stnet.observers import OPENCV_TRACKERS, OpenCVObserver, clipped_box, make_observer
from stnet.tracker import StreamingTracker, TrackerConfig, track_sequence
from tests._scenes import CAM, DEPTHS, FS, RADIUS, BlobSequence


@pytest.fixture(scope="module")
def model() -> STNet:
    torch.manual_seed(0)
    return STNet("lite")


@pytest.mark.parametrize("kind", sorted(OPENCV_TRACKERS))
def test_opencv_observer_follows_a_moving_blob(rig, kind):
    seq = BlobSequence(rig, frames=8)
    obs = OpenCVObserver(kind)
    c0 = seq.centres[0, 0]
    obs.start(seq.frame(CAM, 0), (c0[0] - RADIUS, c0[1] - RADIUS, 2 * RADIUS, 2 * RADIUS))
    for i in range(1, 8):
        box = obs.observe(seq.frame(CAM, i))
        assert box is not None
        centre = np.array([box[0] + box[2] / 2, box[1] + box[3] / 2])
        assert np.linalg.norm(centre - seq.centres[i, 0]) < 3.0


def test_csrt_reports_nothing_after_a_failure_until_restarted():
    """OpenCV's CSRT, after a failure, searches the image's top-left corner (its centre is set to (-1, -1)):
    raw, it reports a blob there that it never saw; the observer reports nothing until `start`. KCF keeps
    its last place and finds the blob again there."""
    import cv2
    background = cv2.GaussianBlur((np.random.default_rng(0).random((288, 360, 3)) * 255).astype(np.uint8), (9, 9), 3)

    def frame(x: int | None, y: int = 100) -> np.ndarray:
        image = background.copy()
        if x is not None:
            image[y:y + 30, x:x + 24] = (200, 80, 40)
        return image

    raw = cv2.TrackerCSRT.create()
    raw.init(frame(200)[..., ::-1].copy(), (200, 100, 24, 30))
    assert raw.update(frame(204)[..., ::-1].copy())[0] and not raw.update(frame(None)[..., ::-1].copy())[0]
    ok, box = raw.update(frame(0, 0)[..., ::-1].copy())
    assert ok and box[0] < 5 and box[1] < 5  # the corner: OpenCV's behaviour this observer guards against
    csrt, kcf = OpenCVObserver("csrt"), OpenCVObserver("kcf")
    for obs in (csrt, kcf):
        obs.start(frame(200), (200, 100, 24, 30))
        assert obs.observe(frame(204)) is not None and obs.observe(frame(None)) is None
    assert csrt.observe(frame(0, 0)) is None and csrt.observe(frame(204)) is None
    assert kcf.observe(frame(204)) is not None
    csrt.start(frame(204), (204, 100, 24, 30))
    box = csrt.observe(frame(206))
    assert box is not None and abs(box[0] + box[2] / 2 - 218) < 3


def test_observer_names():
    assert make_observer("stnet") is None
    for name, kind in (("csrt", "csrt"), ("auto", "csrt"), ("kcf", "kcf")):
        observer = make_observer(name)
        assert isinstance(observer, OpenCVObserver) and observer.kind == kind
    with pytest.raises(ValueError, match="observer: expected one of stnet, csrt, kcf, auto"):
        make_observer("mosse")
    with pytest.raises(ValueError, match="kind: expected one of csrt, kcf"):
        OpenCVObserver("mosse")
    with pytest.raises(RuntimeError, match="call start first"):
        OpenCVObserver().observe(np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(ValueError, match="observer: expected one of"):
        TrackerConfig(observer="mosse")
    with pytest.raises(ValueError, match="agreement"):
        TrackerConfig(agreement=0.0)


@given(st.floats(-50, 400), st.floats(-50, 300), st.floats(1, 80), st.floats(1, 80))
def test_clipped_box_lies_inside_the_image(x, y, w, h):
    width, height = 360, 288
    if not (x < width and y < height and x + w > 0 and y + h > 0) or min(round(x + w), width) <= max(0, round(x)) \
            or min(round(y + h), height) <= max(0, round(y)):
        return
    bx, by, bw, bh = clipped_box((x, y, w, h), width, height)
    assert bx >= 0 and by >= 0 and bx + bw <= width and by + bh <= height and bw >= 4 and bh >= 4


@pytest.mark.parametrize("observer", ["csrt", "kcf"])
def test_tracker_with_an_opencv_observer_reports_its_box(model, rig, observer):
    """On blobs the untrained network's own peak is anywhere; where it confirms the observer (agreement
    wide enough to always hold) the estimate is the observer's box centre, which follows the blob."""
    seq = BlobSequence(rig, frames=6)
    wide = TrackerConfig(observer=observer, agreement=100.0)
    tracks = track_sequence(model, seq, CAM, depths=DEPTHS, config=wide, progress=False)
    for tr in tracks:
        k = int(tr.speaker[-1]) - 1
        err = np.linalg.norm(tr.uv - seq.centres[tr.frames, k], axis=1)
        assert err.max() < 3.0, (tr.speaker, err)
        assert not any("restart" in s for s in tr.state)


def test_tracker_restarts_the_observer_where_the_peak_disagrees(model, rig):
    seq = BlobSequence(rig, frames=4)
    tight = TrackerConfig(observer="csrt", agreement=1e-6)  # the peak never lies exactly on CSRT's centre
    tracks = track_sequence(model, seq, CAM, depths=DEPTHS, config=tight, progress=False)
    assert all("restart" in s for tr in tracks for s in tr.state)


def test_auto_observer_is_csrt_for_several_speakers_and_stnet_for_one(model, rig):
    seq = BlobSequence(rig, frames=5)

    def run(observer, init=None):
        return track_sequence(model, seq, CAM, init, DEPTHS, TrackerConfig(observer=observer), progress=False)

    c0 = seq.centres[0, 0]
    one = {"person1": (c0[0] - RADIUS, c0[1] - RADIUS, 2 * RADIUS, 2 * RADIUS)}
    for auto, other in [(run("auto"), run("csrt")), (run("auto", one), run("stnet", one))]:
        assert [t.speaker for t in auto] == [t.speaker for t in other]
        for a, b in zip(auto, other):
            np.testing.assert_array_equal(a.uv, b.uv)
            assert a.state == b.state


def test_auto_observer_keeps_up_while_one_speaker_is_tracked(model, rig, monkeypatch):
    """One speaker: its CSRT observes every frame (unused), so that when a second speaker joins it is
    current and goes on without a restart."""
    seq = BlobSequence(rig, frames=4)
    events = []
    start, observe = OpenCVObserver.start, OpenCVObserver.observe
    monkeypatch.setattr(OpenCVObserver, "start",
                        lambda self, image, box: events.append("start") or start(self, image, box))
    monkeypatch.setattr(OpenCVObserver, "observe", lambda self, image: events.append("observe") or observe(self, image))
    tracker = StreamingTracker(model, rig, CAM, DEPTHS, TrackerConfig(observer="auto"))
    boxes = [(c[0] - RADIUS, c[1] - RADIUS, 2 * RADIUS, 2 * RADIUS) for c in seq.centres[0]]
    tracker.add_speaker("p1", seq.frame(CAM, 0), boxes[0])
    tracker.push_audio(seq.audio.read(0, int(seq.times[2] * FS)))
    tracker.push_frame(seq.frame(CAM, 1), float(seq.times[1]))
    assert events == ["start", "observe"]
    tracker.add_speaker("p2", seq.frame(CAM, 1), boxes[1])
    tracker.push_frame(seq.frame(CAM, 2), float(seq.times[2]))
    assert events == ["start", "observe", "start", "observe", "observe"]  # p2 starts; no restart of p1


@pytest.mark.parametrize("patience", [0, 2])
def test_an_observer_no_peak_confirms_is_set_aside(rig, monkeypatch, patience):
    """With θv = inf there is never a visual peak, and with a tiny agreement the fused position never
    confirms CSRT's box either: it is used for `patience` frames, then the observer is set aside (no more
    calls); with patience 0 it never is."""
    torch.manual_seed(0)
    blind = STNet(LITE.replace(theta_v=math.inf))
    calls = []
    observe = OpenCVObserver.observe
    monkeypatch.setattr(OpenCVObserver, "observe", lambda self, image: calls.append(id(self)) or observe(self, image))
    seq = BlobSequence(rig, frames=6)
    config = TrackerConfig(observer="csrt", agreement=1e-6, patience=patience)
    tracks = track_sequence(blind, seq, CAM, depths=DEPTHS, config=config, progress=False)
    observed = len(tracks[0].frames)  # every frame, the first one included
    assert len(calls) == len(tracks) * (patience or observed)
    with pytest.raises(ValueError, match="patience"):
        TrackerConfig(patience=-1)


@given(st.lists(st.tuples(st.floats(0, 1), st.booleans()), min_size=1, max_size=40), st.floats(0.05, 1),
       st.integers(1, 10))
def test_lower_tail_threshold_equals_a_plain_loop(pairs, share, min_count):
    values = np.array([v for v, _ in pairs])
    bad = np.array([b for _, b in pairs])
    best = None
    for v in sorted(set(values.tolist())):
        tail = bad[values <= v]
        if len(tail) >= min_count and tail.mean() >= share:
            best = v
    assert lower_tail_threshold(values, bad, share, min_count) == best


def test_thresholds_round_trip_through_the_checkpoint(model, tmp_path):
    cal = Calibration(0.9, 0.6, 0.25, 100, 0.1, ["blobs cam1"])
    path = save_calibrated(model, cal, tmp_path / "w.safetensors", {"epoch": 3})
    loaded = load_checkpoint(path)
    assert loaded.thresholds == Thresholds(0.9, 0.6)
    assert loaded.config.theta_v == 0.25
    assert TrackerConfig.for_model(loaded).theta1 == 0.9 and TrackerConfig.for_model(loaded).theta2 == 0.6
    assert TrackerConfig.for_model(STNet("lite")).theta1 == PAPER_THRESHOLDS.theta1  # uncalibrated: the paper's
    torch.testing.assert_close(loaded.state_dict(), model.state_dict())


@pytest.mark.parametrize("stored, why", [({"theta1": 0.5, "theta2": 0.7}, "0 < theta2 < theta1"),
                                         ({"theta1": "x"}, "expected theta1 and theta2 numbers")])
def test_bad_stored_thresholds_are_named(model, tmp_path, stored, why):
    path = save_checkpoint(model, tmp_path / "bad.safetensors", metadata={"thresholds": stored})
    with pytest.raises(CheckpointError, match=why):
        load_checkpoint(path)


def test_calibrate_measures_thresholds_in_range(model, rig):
    seq = BlobSequence(rig, frames=8)
    cal = calibrate(model, [seq], config=TrackerConfig(depth="dkmax"), min_count=2, progress=False)
    assert 0 < cal.theta2 < cal.theta1 <= 1
    assert cal.instances == 2 * 8 and cal.views == ["blobs cam1"]
    assert np.isfinite(cal.theta_v)
    with pytest.raises(ValueError, match="judged instances"):
        calibrate(model, [seq], config=TrackerConfig(depth="dkmax"), min_count=1000, progress=False)


def test_calibrate_command_refuses_a_folder_as_out(tmp_path, capsys):
    assert main(["calibrate", "--out", str(tmp_path)]) == 2
    assert "expected a .safetensors file path" in capsys.readouterr().err


def test_thresholds_paper_option_restores_the_paper(model, tmp_path):
    import argparse

    from stnet.commands.track import add_tracker_options, tracker_config
    p = argparse.ArgumentParser()
    add_tracker_options(p)
    calibrated = load_checkpoint(save_calibrated(model, Calibration(0.9, 0.6, 0.25, 10, 0.0, []),
                                                 tmp_path / "c.safetensors"))
    assert (tracker_config(p.parse_args([]), calibrated).theta2) == 0.6
    paper = tracker_config(p.parse_args(["--thresholds", "paper"]), calibrated)
    assert (paper.theta1, paper.theta2) == PAPER_THRESHOLDS and calibrated.config.theta_v == 0.3
    assert tracker_config(p.parse_args(["--theta2", "0.5"]), calibrated).theta2 == 0.5
    options = tracker_config(p.parse_args(["--observer", "csrt", "--patience", "5", "--reacquire", "0",
                                           "--colour-margin", "0.3"]), calibrated)
    assert (options.observer, options.patience, options.reacquire, options.colour_margin) == ("csrt", 5, 0, 0.3)
    assert tracker_config(p.parse_args([]), calibrated).reacquire == TrackerConfig.reacquire


def test_demo_verdict_line():
    row = {"mota": 95.0, "ids": 0, "mae_px": 3.0}
    line = verdict([{**row, "method": "stnet"}, {**row, "method": "csrt", "mota": 90.0}])
    assert line.startswith("verdict: STNet matches or beats CSRT") and "MOTA 95.0 vs 90.0" in line
    worse = verdict([{**row, "method": "stnet", "ids": 2}, {**row, "method": "csrt"}])
    assert "loses to" in worse


def _tracker_with_two(model, rig, separation, coast_rule="appearance"):
    from stnet.tracker import StreamingTracker
    seq = BlobSequence(rig, frames=2)
    config = TrackerConfig(separation=separation, depth="dkmax", coast_rule=coast_rule)
    tracker = StreamingTracker(model, rig, CAM, DEPTHS, config)
    for k, name in enumerate(("a", "b")):
        c = seq.centres[0, k]
        tracker.add_speaker(name, seq.frame(CAM, 0), (c[0] - RADIUS, c[1] - RADIUS, 2 * RADIUS, 2 * RADIUS))
    return tracker


def test_the_speaker_whose_appearance_fits_less_coasts(model, rig):
    tracker = _tracker_with_two(model, rig, 0.5)
    for t in np.arange(5) * 0.04:  # a history: a scores about 2, b about 4
        tracker.speakers["a"].remember(t, torch.tensor([100.0 + 10 * t, 50.0]), 2.0)
        tracker.speakers["b"].remember(t, torch.tensor([200.0, 50.0]), 4.0)
    same = [torch.tensor([150.0, 50.0]), torch.tensor([152.0, 50.0])]  # closer than 0.5 x 28 px
    assert tracker._conflicts(["a", "b"], same, [2.0, 1.0], 0.2) == [False, True]  # b fits 1/4, a 2/2
    assert tracker._conflicts(["a", "b"], same, [0.5, 4.0], 0.2) == [True, False]
    apart = [torch.tensor([150.0, 50.0]), torch.tensor([180.0, 50.0])]
    assert tracker._conflicts(["a", "b"], apart, [0.5, 4.0], 0.2) == [False, False]
    assert _tracker_with_two(model, rig, 0.0)._conflicts(["a", "b"], same, [0.5, 4.0], 0.2) == [False, False]


def test_with_the_motion_rule_the_speaker_off_its_course_coasts(model, rig):
    from stnet.tracker import MOTION_TIE
    tracker = _tracker_with_two(model, rig, 0.5, "motion")
    for k in range(5):  # a walks right 5 px a frame towards u = 150, b stands at u = 151; twins: same scores
        tracker.speakers["a"].remember(k * 0.04, torch.tensor([125.0 + 5 * k, 50.0]), 2.0)
        tracker.speakers["b"].remember(k * 0.04, torch.tensor([151.0, 50.0]), 2.0)
    scale = tracker.speakers["a"].scale
    # a at 150 is where its motion puts it, b 1 px from its spot: a tie, the appearance decides (b fits less)
    assert tracker._conflicts(["a", "b"], [torch.tensor([150.0, 50.0]), torch.tensor([150.0, 50.0])],
                              [2.0, 1.0], 0.2) == [False, True]
    # both estimates went on with a to 175 (b was taken along): b strayed 24 px, a none, beyond the tie
    assert 24.0 / scale > MOTION_TIE
    together = [torch.tensor([175.0, 50.0]), torch.tensor([175.0, 50.0])]
    assert tracker._conflicts(["a", "b"], together, [2.0, 2.0], 0.4) == [False, True]
    # ... even where b's appearance fits better: the motion decides first
    assert tracker._conflicts(["a", "b"], together, [1.0, 2.0], 0.4) == [False, True]
    # the appearance rule would let a coast there
    tracker.config = TrackerConfig(separation=0.5, depth="dkmax", coast_rule="appearance")
    assert tracker._conflicts(["a", "b"], together, [1.0, 2.0], 0.4) == [True, False]


def test_coasting_continues_the_recent_motion_then_holds(model, rig):
    from stnet.tracker import MAX_COAST_S
    state = _tracker_with_two(model, rig, 0.5).speakers["a"]
    for k in range(5):  # 2 px a frame to the right at 25 frames/s: 50 px/s
        state.remember(k * 0.04, torch.tensor([100.0 + 2 * k, 80.0]), 1.0)
    np.testing.assert_allclose(state.predict(0.16 + 0.2).numpy(), [108.0 + 10.0, 80.0])
    np.testing.assert_allclose(state.predict(0.16 + 10.0).numpy(), [108.0 + 50 * MAX_COAST_S, 80.0])
    assert state.appearance(0.5) == 0.5


def test_a_speaker_coasting_longer_than_the_limit_sets_its_observer_aside(model, rig, monkeypatch):
    """Two speakers always in conflict (a coasts): a's CSRT observes until a has coasted for longer than
    MAX_COAST_S, then it is set aside (no more calls); b's observes on every frame."""
    from stnet.tracker import MAX_COAST_S
    seq = BlobSequence(rig, frames=2)
    tracker = StreamingTracker(model, rig, CAM, DEPTHS, TrackerConfig(observer="csrt", depth="dkmax"))
    for k, name in enumerate(("a", "b")):
        c = seq.centres[0, k]
        tracker.add_speaker(name, seq.frame(CAM, 0), (c[0] - RADIUS, c[1] - RADIUS, 2 * RADIUS, 2 * RADIUS))
    calls = {id(tracker.speakers[s].observer): s for s in ("a", "b")}
    seen = []
    observe = OpenCVObserver.observe
    monkeypatch.setattr(OpenCVObserver, "observe",
                        lambda self, image: seen.append(calls[id(self)]) or observe(self, image))
    monkeypatch.setattr(StreamingTracker, "_conflicts", lambda self, ids, uv, scores, t: [True, False])
    times = np.arange(50) * 0.04
    for t in times:
        tracker.push_frame(seq.frame(CAM, 1), float(t))
    coasted = int(np.sum(times - times[0] <= MAX_COAST_S + 1e-9)) + 1  # observed up to the frame past the limit
    assert (seen.count("a"), seen.count("b")) == (coasted, len(times))
    assert tracker.speakers["a"].set_aside and not tracker.speakers["b"].set_aside


def test_separation_must_not_be_negative():
    with pytest.raises(ValueError, match="separation"):
        TrackerConfig(separation=-1.0)
    with pytest.raises(ValueError, match="coast_rule"):
        TrackerConfig(coast_rule="loudness")
