"""The variant syntax of the tuning benchmarks (`benchmarks.tune_tracker.parse_changes`), shared by
`tune_tracker`, `tune_depth`, `tune_fusion` and `tune_ao`: each value is read as its field's type; their
recorded inputs (`benchmarks._cache.cached`); the audio-only replay."""

from __future__ import annotations

import pytest

from benchmarks.tune_tracker import parse_changes
from stnet.kalman import KalmanNoise
from stnet.multicam import FusionConfig


def test_values_take_their_fields_types():
    name, changes = parse_changes("old=drop_tags:clamped+bad-frame,sigma_audio_single:0.3,quality_weights:false",
                                  FusionConfig)
    assert name == "old"
    assert changes == {"drop_tags": ("clamped", "bad-frame"), "sigma_audio_single": 0.3, "quality_weights": False}
    assert FusionConfig(**changes).drop_tags == ("clamped", "bad-frame")
    assert parse_changes("a=accel:2", KalmanNoise) == ("a", {"accel": 2.0})
    assert parse_changes("plain=", FusionConfig) == ("plain", {})


def test_unknown_fields_and_bad_booleans_are_named():
    with pytest.raises(SystemExit, match="no FusionConfig field 'gate'; fields: sigma_px"):
        parse_changes("x=gate:3", FusionConfig)
    with pytest.raises(SystemExit, match="quality_weights takes true or false, got 'yes'"):
        parse_changes("x=quality_weights:yes", FusionConfig)


def test_recorded_inputs_are_made_once_and_never_half_written(tmp_path):
    from benchmarks._cache import cached

    calls = []
    path = tmp_path / "inputs" / "view.pkl"
    assert cached(path, lambda x: calls.append(x) or {"x": x}, 3) == {"x": 3}
    assert cached(path, lambda x: calls.append(x) or {"x": x}, 4) == {"x": 3} and calls == [3]

    def fails() -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        cached(tmp_path / "other.pkl", fails)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["inputs"]


def test_audio_only_replay_with_todays_levels_is_the_baseline_itself(rig):
    """`benchmarks.tune_ao` replays the recorded audio-only inputs through a new filter: with the default
    levels it must give back the baseline's own track, and other levels must change it."""
    import numpy as np

    from benchmarks.tune_ao import record, replay
    from stnet.baselines.ao import AUDIO_ONLY
    from tests._scenes import CAM, BlobSequence

    seq = BlobSequence(rig, frames=24, offset=0.4)
    track, inputs = record(seq, CAM)
    assert len(inputs) == sum(s != "no-audio" for s in track.state) >= 10
    again = replay(track, inputs, seq, CAM, AUDIO_ONLY)
    assert np.array_equal(again.uv, track.uv, equal_nan=True) and again.state == track.state
    deaf = KalmanNoise(accel=0.1, sigma_audio=0.01, min_confidence=50.0, full_confidence=50.0)
    slow = replay(track, inputs, seq, CAM, deaf)
    assert not np.allclose(slow.xyz, track.xyz, equal_nan=True)
