"""Compare STNet tracker settings on validation scenes: `python -m benchmarks.tune_tracker`

The tracker's own choices (the visual observer, the agreement gate, θ1/θ2, identity handling) are tuned
here, on training-split scenes only (default `av16.3-sim:train`, simulated where missing; add
robust-train scenes by folder), never on a test split. Each variant is a `TrackerConfig` override
written NAME=FIELD:VALUE[,FIELD:VALUE...]; CSRT runs beside them as the reference. Prints one table:
SOT MAE px / ACC %, MOT MAE px / MOTA / IDS, averaged over the views; --json writes every row.

    python -m benchmarks.tune_tracker --variant own=observer:stnet --variant csrt=observer:csrt
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time

import numpy as np

from stnet.commands.eval import load_sources, select_views
from stnet.evaluate import ground_truth, run_method, score
from stnet.model import STNet, load_model
from stnet.tracker import TrackerConfig

REFERENCE = "csrt-alone"
"""The name of OpenCV's CSRT baseline in the table (a variant may use the observer "csrt")."""


def parse_variant(text: str, model: STNet) -> tuple[str, TrackerConfig]:
    """NAME=FIELD:VALUE,... -> (NAME, `TrackerConfig.for_model(model)` with those fields); values are read
    as the field's type."""
    name, _, body = text.partition("=")
    fields = {f.name: f for f in dataclasses.fields(TrackerConfig)}
    changes: dict = {}
    for item in filter(None, body.split(",")):
        key, _, value = item.partition(":")
        if key not in fields:
            raise SystemExit(f"--variant {text}: no TrackerConfig field {key!r}; fields: {', '.join(fields)}")
        default = getattr(TrackerConfig(), key)
        if isinstance(default, bool):
            if value not in ("true", "false"):
                raise SystemExit(f"--variant {text}: {key} takes true or false, got {value!r}")
            changes[key] = value == "true"
        else:
            changes[key] = type(default)(value) if isinstance(default, (int, float)) else value
    return name, TrackerConfig.for_model(model, **changes)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sources", nargs="*", default=["av16.3-sim:train"], help="splits or sequence folders")
    p.add_argument("--variant", action="append", default=[], help="NAME=FIELD:VALUE,... (repeatable)")
    p.add_argument("--cameras", help="comma-separated cameras (default: all)")
    p.add_argument("--no-csrt", action="store_true", help="leave out the CSRT reference")
    p.add_argument("--weights", help="checkpoint (default: the shipped weights); variants start from its calibrated "
                                     "thresholds (TrackerConfig.for_model)")
    p.add_argument("--json", help="write every row to this file")
    args = p.parse_args()
    model = load_model(args.weights)
    variants = [parse_variant(v, model) for v in args.variant] or [("default", TrackerConfig.for_model(model))]
    views = select_views(load_sources(args.sources), args.cameras.split(",") if args.cameras else None, False)
    rows = []
    for seq, cam in views:
        truth = ground_truth(seq, cam)
        jobs = [(name, "stnet", cfg) for name, cfg in variants] + ([] if args.no_csrt else [(REFERENCE, "csrt", None)])
        for name, method, cfg in jobs:
            t0 = time.perf_counter()
            row = score(seq, cam, run_method(method, model, seq, cam, cfg), name, truth)
            row["seconds"] = time.perf_counter() - t0
            rows.append(row)
            print(f"{seq.name} {cam} {name}: MAE {row['mae_px']:.2f} px, MOTA {row['mota']:.1f}, "
                  f"{row['seconds']:.1f} s", flush=True)
    print("\n| variant | SOT MAE px | SOT ACC % | MOT MAE px | MOTA | IDS | s/view |")
    print("|---|---|---|---|---|---|---|")
    for name in [n for n, _ in variants] + ([] if args.no_csrt else [REFERENCE]):
        mine = [r for r in rows if r["method"] == name]
        sot, mot = [r for r in mine if r["persons"] == 1], [r for r in mine if r["persons"] > 1]
        print(f"| {name} | {_mean(sot, 'mae_px'):.2f} | {_mean(sot, 'acc'):.1f} | {_mean(mot, 'mae_px'):.2f} | "
              f"{_mean(mot, 'mota'):.2f} | {sum(r['ids'] for r in mot)} | {_mean(mine, 'seconds'):.1f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1, default=float)


def _mean(rows: list[dict], key: str) -> float:
    values = [r[key] for r in rows if r[key] is not None and math.isfinite(r[key])]
    return float(np.mean(values)) if values else math.nan


if __name__ == "__main__":
    main()
