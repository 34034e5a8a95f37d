"""The `stnet` command: `stnet <command> --help` for each command's options.

One module per sub-command, on top of the library (the library never imports a command). Each module
has ``add_parser(subparsers)``, which adds its parser and sets ``run``: a function of the parsed
arguments that returns a summary dict (printed as JSON with ``--json``) or an exit status.
"""

from __future__ import annotations

import argparse
import sys
from importlib import import_module

from ..strict_json import to_json

COMMANDS = ("simulate", "train", "calibrate", "track", "eval", "demo")
"""The sub-commands, in the order `stnet --help` lists them; `stnet.commands.<name>` implements each."""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="stnet", description="STNet audio-visual speaker tracking on calibrated rigs (AV16.3 built in).")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        import_module(f"{__name__}.{name}").add_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        summary = args.run(args)
    except (ValueError, FileNotFoundError, FloatingPointError) as exc:
        print(f"stnet {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C: the outputs were staged (`stnet.atomic.staged_files`), none is left
        print(f"stnet {args.command}: interrupted", file=sys.stderr)
        return 130
    if isinstance(summary, int):  # the command printed its own output and chose its exit status
        return summary
    if getattr(args, "json", False):
        print(to_json(summary, indent=1))
    return 0
