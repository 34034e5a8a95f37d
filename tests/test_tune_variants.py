"""The variant syntax of the tuning benchmarks (`benchmarks.tune_tracker.parse_changes`), shared by
`tune_tracker`, `tune_depth` and `tune_fusion`: each value is read as its field's type, and their recorded
inputs (`benchmarks._cache.cached`)."""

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
