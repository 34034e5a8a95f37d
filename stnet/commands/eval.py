"""`stnet eval`: every method on a split's sequences and cameras; results.md and results.json."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .. import evaluate as protocol
from ..atomic import write_text
from ..evaluate import METHODS, evaluate, tables
from ..model import load_model
from ..sim.pipeline import split_sequences
from .track import add_tracker_options, tracker_config


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="evaluate every method on a split (tables like the paper's)",
                       description=protocol.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--split", default="av16.3-sim:test", help="split name (default: av16.3-sim:test)")
    p.add_argument("--weights", type=Path, default=None, help="STNet checkpoint (default: shipped weights)")
    p.add_argument("--methods", default=",".join(METHODS), help=f"comma-separated subset of {','.join(METHODS)}")
    p.add_argument("--cameras", default=None, help="comma-separated cameras (default: all)")
    add_tracker_options(p)
    p.add_argument("--out", type=Path, required=True, help="output folder for results.md and results.json")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> dict:
    methods = tuple(m for m in args.methods.split(",") if m)
    unknown = set(methods) - set(METHODS)
    if unknown:
        raise ValueError(f"--methods: unknown {sorted(unknown)}; expected a subset of {', '.join(METHODS)}")
    model = load_model(args.weights) if {"stnet", "vo"} & set(methods) else None
    config = tracker_config(args)
    rows = evaluate(split_sequences(args.split), model, args.cameras.split(",") if args.cameras else None, methods,
                    config=config)
    md = (f"# {args.split}\n\nSTNet tracker: θ1 {config.theta1}, θ2 {config.theta2}, update/reset "
          f"{config.update_reset}\n\n" + tables(rows))
    write_text(args.out / "results.md", md + "\n")
    write_text(args.out / "results.json", json.dumps(rows, indent=1, default=str) + "\n")
    if not args.json:
        print(md)
    return {"rows": rows, "files": [str(args.out / "results.md"), str(args.out / "results.json")]}
