"""Compare STNet tracker settings on validation scenes: `python -m benchmarks.tune_tracker`

The tracker's own choices (the visual observer, the agreement gate, θ1/θ2, identity handling) are tuned
here, on training-split scenes only (default `av16.3-sim:train`, simulated where missing; add
robust-train scenes by folder), never on a test split. Each variant is a `TrackerConfig` override
written NAME=FIELD:VALUE[,FIELD:VALUE...]; CSRT runs beside them as the reference. Prints one table:
SOT MAE px / ACC %, MOT MAE px / MOTA / IDS, averaged over the views; --json writes every row. With
--fuse each sequence's cameras are tracked in step (`stnet.multicam.track_cameras`), with the fusion's
feedback off, on, single (while one speaker is tracked) or all three, and each camera's own tracks and the
fused ones are scored.

    python -m benchmarks.tune_tracker --variant own=observer:stnet --variant csrt=observer:csrt
    python -m benchmarks.tune_tracker data/validation --fuse all --variant motion=coast_rule:motion
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import time
from collections.abc import Callable

import numpy as np

from stnet.atomic import write_text
from stnet.commands.eval import load_sources, select_views
from stnet.evaluate import ground_truth, run_method, score
from stnet.model import STNet, load_model
from stnet.multicam import FEEDBACK, FusionConfig, track_cameras
from stnet.tracker import TrackerConfig

REFERENCE = "csrt-alone"
"""The name of OpenCV's CSRT baseline in the table (a variant may use the observer "csrt")."""


def parse_changes(text: str, kind: type) -> tuple[str, dict]:
    """NAME=FIELD:VALUE,... -> (NAME, {field: value}) for the dataclass `kind`; values are read as the
    field's default's type (true / false for booleans, A+B+C for tuples of strings)."""
    name, _, body = text.partition("=")
    fields = {f.name: f for f in dataclasses.fields(kind)}
    changes: dict = {}
    for item in filter(None, body.split(",")):
        key, _, value = item.partition(":")
        if key not in fields:
            raise SystemExit(f"--variant {text}: no {kind.__name__} field {key!r}; fields: {', '.join(fields)}")
        default = getattr(kind(), key)
        if isinstance(default, bool):
            if value not in ("true", "false"):
                raise SystemExit(f"--variant {text}: {key} takes true or false, got {value!r}")
            changes[key] = value == "true"
        elif isinstance(default, tuple):
            changes[key] = tuple(filter(None, value.split("+")))
        else:
            changes[key] = type(default)(value) if isinstance(default, (int, float)) else value
    return name, changes


def parse_variant(text: str, model: STNet) -> tuple[str, TrackerConfig]:
    """NAME=FIELD:VALUE,... -> (NAME, `TrackerConfig.for_model(model)` with those fields)."""
    name, changes = parse_changes(text, TrackerConfig)
    return name, TrackerConfig.for_model(model, **changes)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sources", nargs="*", default=["av16.3-sim:train"], help="splits or sequence folders")
    p.add_argument("--variant", action="append", default=[], help="NAME=FIELD:VALUE,... (repeatable)")
    p.add_argument("--cameras", help="comma-separated cameras (default: all)")
    p.add_argument("--no-csrt", action="store_true", help="leave out the CSRT reference")
    p.add_argument("--weights", help="checkpoint (default: the shipped weights); variants start from its calibrated "
                                     "thresholds (TrackerConfig.for_model)")
    p.add_argument("--fuse", choices=(*FEEDBACK, "all"), default=None,
                   help="track each sequence's cameras in step (stnet.multicam.track_cameras) with feedback off, on, "
                        "single or all three, and score each camera's own tracks (NAME-cameras[-fb|-fb1]) and the "
                        "fused ones (NAME-fused[-fb|-fb1]) instead of one camera at a time")
    p.add_argument("--json", help="write every row to this file")
    args = p.parse_args()
    model = load_model(args.weights)
    variants = [parse_variant(v, model) for v in args.variant] or [("default", TrackerConfig.for_model(model))]
    sequences = load_sources(args.sources)
    cameras = args.cameras.split(",") if args.cameras else None
    rows = []
    if args.fuse:
        rows = fused_rows(model, sequences, cameras, variants, args.fuse)
    else:
        for seq, cam in select_views(sequences, cameras, False):
            truth = ground_truth(seq, cam)
            jobs = [(name, "stnet", cfg) for name, cfg in variants]
            jobs += [] if args.no_csrt else [(REFERENCE, "csrt", None)]
            for name, method, cfg in jobs:
                t0 = time.perf_counter()
                row = score(seq, cam, run_method(method, model, seq, cam, cfg), name, truth)
                row["seconds"] = time.perf_counter() - t0
                rows.append(row)
                _report(row)
    print_table(rows, {
        "SOT MAE px": mean_column("sot", "mae_px", 2), "SOT ACC %": mean_column("sot", "acc", 1),
        "MOT MAE px": mean_column("mot", "mae_px", 2), "MOTA": mean_column("mot", "mota", 2),
        "IDS": lambda mine, sot, mot: str(sum(r["ids"] for r in mot)),
        "s/view": mean_column("all", "seconds", 1)}, args.json)


def mean_column(part: str, key: str, digits: int) -> Callable[[list, list, list], str]:
    """A `print_table` column: the mean of `key` over a method's rows of `part` ("all", "sot" or "mot"),
    with `digits` decimals."""
    index = ("all", "sot", "mot").index(part)
    return lambda *parts: f"{mean_of(parts[index], key):.{digits}f}"


def print_table(rows: list[dict], columns: dict[str, Callable[[list, list, list], str]], json_path: str | None,
                first: str = "variant") -> None:
    """Print a Markdown table with one line per method of the score `rows`, each column a function of
    (that method's rows, its SOT rows, its MOT rows); write every row to `json_path` unless None."""
    print(f"\n| {first} | " + " | ".join(columns) + " |")
    print("|---" * (len(columns) + 1) + "|")
    for name in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == name]
        sot, mot = [r for r in mine if r["persons"] == 1], [r for r in mine if r["persons"] > 1]
        print(f"| {name} | " + " | ".join(cell(mine, sot, mot) for cell in columns.values()) + " |")
    if json_path:
        write_text(json_path, json.dumps(rows, indent=1, default=float))


def fused_rows(model: STNet, sequences: list, cameras: list[str] | None, variants: list[tuple[str, TrackerConfig]],
               feedback: str) -> list[dict]:
    """Score rows of every variant with each sequence's cameras tracked in step: per camera its own tracks
    and the fused ones, for feedback "off", "on", "single" or "all" three."""
    rows = []
    settings = FEEDBACK if feedback == "all" else (feedback,)
    for seq in sequences:
        cams = [c for c in seq.cameras if cameras is None or c in cameras]
        truths = {c: ground_truth(seq, c) for c in cams}
        for (name, cfg), mode in itertools.product(variants, settings):
            t0 = time.perf_counter()
            result = track_cameras(model, seq, cams, config=cfg, fusion=FusionConfig(feedback=mode), progress=False)
            seconds = (time.perf_counter() - t0) / len(cams)
            tag = {"off": "", "on": "-fb", "single": "-fb1"}[mode]
            for c in cams:
                for kind, tracks in (("cameras", result.single[c]), ("fused", result.fused.per_camera[c])):
                    row = score(seq, c, tracks, f"{name}-{kind}{tag}", truths[c])
                    row["seconds"] = seconds
                    rows.append(row)
                    _report(row)
    return rows


def _report(row: dict) -> None:
    print(f"{row['sequence']} {row['camera']} {row['method']}: MAE {row['mae_px']:.2f} px, MOTA {row['mota']:.1f}, "
          f"3D {row['mae_3d_m']:.3f} m, {row['seconds']:.1f} s", flush=True)


def mean_of(rows: list[dict], key: str) -> float:
    """The mean of the finite `key` values of `rows` (NaN if none)."""
    values = [r[key] for r in rows if r[key] is not None and math.isfinite(r[key])]
    return float(np.mean(values)) if values else math.nan


if __name__ == "__main__":
    main()
