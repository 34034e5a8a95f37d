"""The `stnet` command: `stnet <command> --help` for each command's options."""

from __future__ import annotations

import argparse
import json
import sys

from . import demo, evaluate, track_cli
from .sim.cli import add_simulate_parser, run_simulate
from .sim.pipeline import split_sequences
from .training.cli import add_train_parser


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="stnet", description="STNet audio-visual speaker tracking on calibrated rigs (AV16.3 built in).")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_simulate_parser(sub).set_defaults(run=run_simulate)
    add_train_parser(sub, resolve_split=split_sequences)
    track_cli.add_parser(sub)
    evaluate.add_parser(sub, split_sequences)
    demo.add_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        summary = args.run(args)
    except (ValueError, FileNotFoundError, FloatingPointError) as exc:
        print(f"stnet {args.command}: error: {exc}", file=sys.stderr)
        return 2
    if isinstance(summary, int):  # the command printed its own output and chose its exit status
        return summary
    if getattr(args, "json", False):
        print(json.dumps(summary, indent=1, default=str))
    return 0

