"""Track files: CSV round trip, NaN cells, bad files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stnet.tracks import Track, read_csv, write_csv, write_json


def sample_tracks() -> list[Track]:
    g = np.random.default_rng(0)
    a = Track("person1", np.arange(5), np.arange(5) * 0.04, g.uniform(0, 300, (5, 2)).round(3),
              g.uniform(-1, 1, (5, 3)).round(4), np.linspace(0.9, 1, 5), ["track", "update", "reset", "track", "track"])
    b = Track("person2", np.arange(3), np.arange(3) * 0.04, np.array([[1.0, 2.0], [np.nan, np.nan], [3.5, 4.25]]))
    return [a, b]


def test_csv_round_trip(tmp_path):
    tracks = sample_tracks()
    write_csv(tracks, tmp_path / "t.csv")
    back = read_csv(tmp_path / "t.csv")
    assert [t.speaker for t in back] == ["person1", "person2"]
    for a, b in zip(tracks, back):
        np.testing.assert_allclose(a.uv, b.uv, rtol=1e-6)
        np.testing.assert_allclose(a.xyz, b.xyz, rtol=1e-5)
        np.testing.assert_allclose(a.quality, b.quality, rtol=1e-6)
        assert a.state == b.state and np.array_equal(a.frames, b.frames)
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]  # no temporary file left beside it


def test_json_has_nulls_not_nan(tmp_path):
    write_json(sample_tracks(), tmp_path / "t.json", camera="cam1")
    doc = json.loads((tmp_path / "t.json").read_text())
    assert doc["meta"] == {"camera": "cam1"} and doc["tracks"][1]["uv"][1] == [None, None]


def test_bad_track_and_file(tmp_path):
    with pytest.raises(ValueError, match=r"Track\.state"):
        Track("p", np.arange(2), np.zeros(2), np.zeros((2, 2)), state=["track"])
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match=r"bad\.csv, line 1: expected the columns"):
        read_csv(tmp_path / "bad.csv")
