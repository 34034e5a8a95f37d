"""What a user gets from the commands: strict JSON everywhere, files that state their units and frames,
the legend of metrics.md, a summary written after scoring, and the plots."""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np
import pytest

from stnet.commands import main
from stnet.plots import MapSnapshot, SpeakerMap, plot_acoustic_maps, plot_errors, snapshot_frames, state_category
from stnet.strict_json import loads_strict, to_json
from stnet.tracks import COLUMNS, Track, read_csv

STNET = Path(__file__).resolve().parents[1] / "stnet"


def test_strict_json_writes_null_and_the_strict_reader_refuses_nan():
    text = to_json({"a": math.nan, "b": [1.0, np.float32(np.inf)], "c": np.arange(2), "d": Path("x")})
    assert loads_strict(text) == {"a": None, "b": [1.0, None], "c": [0, 1], "d": "x"}
    for bad in ('{"a": NaN}', "[Infinity]", "[-Infinity]"):
        with pytest.raises(ValueError, match="not strict JSON"):
            loads_strict(bad)


def test_every_json_the_package_writes_goes_through_the_strict_writer():
    """json.dumps allows NaN by default; stnet writes JSON only with `to_json` (allow_nan=False)."""
    offenders = [f"{p.relative_to(STNET.parent)}:{n}" for p in sorted(STNET.rglob("*.py")) if p.name != "strict_json.py"
                 for n, line in enumerate(p.read_text().splitlines(), 1) if re.search(r"\bjson\.dumps?\(", line)]
    assert offenders == []


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "out"
    assert main(["demo", "--out", str(out), "--duration", "2", "--json"]) == 0
    return out


def test_every_json_file_of_the_demo_is_strict(demo):
    files = sorted(demo.rglob("*.json"))
    assert {"summary.json", "metrics.json", "tracks.json", "tracks.schema.json"} <= {f.name for f in files}
    assert any(f.name.endswith("_stnet.json") for f in files)  # the scene's sidecars too
    for f in files:
        loads_strict(f.read_text())


def test_summary_is_written_after_scoring_with_metrics_files_and_time(demo):
    summary = loads_strict((demo / "summary.json").read_text())
    assert summary["seconds"] > 0 and summary["metrics"] and {r["method"] for r in summary["metrics"]} >= {"stnet"}
    assert all(Path(f).is_file() for f in summary["files"])
    assert {Path(f).name for f in summary["files"]} >= {"tracks.csv", "metrics.json", "errors.png", "acoustic_maps.png",
                                                       "overlay.mp4", "rig.png", "tracks.schema.json"}
    metrics = loads_strict((demo / "metrics.json").read_text())
    assert metrics["rows"] == summary["metrics"] and "mae_px" in metrics["units"]
    assert set(metrics["methods"]) >= {r["method"] for r in metrics["rows"]}


def test_metrics_md_explains_the_method_names(demo):
    md = (demo / "metrics.md").read_text()
    for method in {r["method"] for r in loads_strict((demo / "metrics.json").read_text())["rows"]}:
        assert re.search(rf"^- `{method}`: \w", md, re.M), method


def test_tracks_state_their_units_and_frames(demo):
    schema = loads_strict((demo / "tracks.schema.json").read_text())
    assert [f["name"] for f in schema["fields"]] == COLUMNS and schema["missingValues"] == [""]
    described = {f["name"]: f["description"] for f in schema["fields"]}
    assert "0-based" in described["u"] and "audio clock" in described["time"] and "metres" in described["x"]
    with (demo / "tracks.csv").open() as f:
        assert next(csv.reader(f)) == COLUMNS  # plain CSV: readers need no options
    assert read_csv(demo / "tracks.csv")
    doc = loads_strict((demo / "tracks.json").read_text())
    assert "0-based" in doc["units"]["uv"] and "metres" in doc["units"]["xyz"]


def test_plots_are_written(tmp_path):
    n = 40
    t = np.arange(n) / 25
    tr = Track("person1", np.arange(n), t, np.c_[100 + t, 80 + t], quality=np.linspace(0.9, 0.99, n),
               state=["track"] * 30 + ["update"] * 5 + ["no-face+reset"] * 5)
    truth = {"person1": np.c_[101 + t, 80 + t]}
    path = plot_errors([tr], truth, tmp_path / "errors.png", "test", thresholds=(0.98, 0.94))
    assert path.stat().st_size > 10_000
    assert [state_category(s) for s in ("track", "no-face+reset", "clamped+update", "bad-frame")] == \
        ["track", "reset", "update", "other"]
    image = np.full((288, 360, 3), 90, np.uint8)
    maps = np.zeros((96, 120))
    maps[40:50, 50:60] = 0.3
    snap = MapSnapshot(3, 0.12, image, maps, (165.0, 135.0), 2.5,
                       {"person1": SpeakerMap(np.random.default_rng(0).random((40, 40)), (40, 20, 160, 140),
                                              (100.0, 80.0), (101.0, 80.0))})
    assert plot_acoustic_maps([snap, snap], tmp_path / "maps.png").stat().st_size > 10_000
    assert snapshot_frames(0, 39, 4) == [5, 16, 28, 39] and snapshot_frames(3, 4, 4) == [3, 4]
