"""`stnet simulate`: render and hear synthetic scenes on a calibrated rig, stored in the AV16.3 layout."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from ..strict_json import to_json
from .conditions import CONDITIONS, PRESETS
from .pipeline import simulate, simulate_split
from .scenarios import SCENARIOS
from .splits import FAMILY, SPLITS

EXAMPLES = """\
examples:
  stnet simulate sot-walk --seed 3 --out data/sim                 one scene, 15 s, procedural voice
  stnet simulate mot-cross --seed 7 --duration 20 --rt60 0.6 --snr 15 --out data/sim
  stnet simulate sot-sit --seed 1 --voice speech.wav --out data/sim   real speech from a wav file
  stnet simulate sot-stand --seed 2 --condition dark,interferer --out data/sim   vision and audio fail
  stnet simulate --split av16.3-sim:test --out data/av16.3-sim    the benchmark's test scenes
  stnet simulate --split av16.3-sim:robust --out data/av16.3-sim  one scene per condition
  stnet simulate --list                                           scenarios, conditions and splits

scenarios:
""" + "\n".join(f"  {name:20s}{fn.__doc__.splitlines()[0]}" for name, fn in SCENARIOS.items()) + """

conditions (--condition):
""" + "\n".join(f"  {c.name:20s}{c.modality}: {c.summary}" for c in CONDITIONS.values()) + "\n" + "\n".join(
    f"  {name:20s}{' + '.join(names)}" for name, names in PRESETS.items())


def add_simulate_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the `simulate` command to `subparsers`; `run_simulate(args)` runs it."""
    p = subparsers.add_parser(
        "simulate", help="synthesise audio-visual scenes with exact ground truth (AV16.3 layout)",
        description="Render three calibrated cameras (lens distortion, lighting, noise, motion blur) and "
                    "16 microphones (image-source room acoustics, moving talkers) of a scripted scene, "
                    "and write it as an AV16.3 sequence with exact ground truth. Same seed, same bytes.",
        epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", nargs="?", help=f"one of: {', '.join(SCENARIOS)}")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", type=Path, help="output folder; the sequence goes to OUT/<scenario>-s<seed>/")
    p.add_argument("--split", choices=[*SPLITS, *FAMILY], help="simulate a benchmark split instead")
    p.add_argument("--condition", help="comma-separated conditions where vision or audio fails (see below)")
    p.add_argument("--duration", type=float, help="seconds (default: the scenario's, 15 s)")
    p.add_argument("--rt60", type=float, default=0.4, help="reverberation time in s, 0 = anechoic (default 0.4)")
    p.add_argument("--snr", type=float, default=30.0, help="microphone noise, dB below the speech (default 30)")
    p.add_argument("--voice", default="procedural",
                   help="procedural (default), espeak (needs espeak-ng), or FILE.wav[,FILE2.wav...] of real speech")
    p.add_argument("--video", choices=["jpg", "avi"], default="jpg", help="frame folders (default) or avi files")
    p.add_argument("--cameras", help="comma-separated subset of the rig's cameras (default: all)")
    p.add_argument("--rig", default="av16.3", help="av16.3 (default) or a calibration folder")
    p.add_argument("--name", help="sequence name (default <scenario>-s<seed>)")
    p.add_argument("--shutter", type=float, default=0.02,
                   help="exposure time in s for the motion blur, 0 = none (default 0.02)")
    p.add_argument("--max-order", type=int, default=10, help="image-source reflection order (default 10)")
    p.add_argument("--workers", type=int, help="processes (default: CPU count, at most 4)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing sequence folder")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print a machine-readable summary on stdout")
    p.add_argument("--list", action="store_true", help="list the scenarios and splits and exit")
    return p


def run_simulate(args: argparse.Namespace) -> int:
    """Run `stnet simulate` with parsed `args`; returns the exit status."""
    if args.list:
        return _list(args.json)
    if args.out is None or (args.scenario is None) == (args.split is None):
        print("stnet simulate: give --out and either a SCENARIO or --split (see --help)", file=sys.stderr)
        return 2
    if args.split and args.condition:
        print("stnet simulate: --condition applies to one SCENARIO; a split lists its own conditions", file=sys.stderr)
        return 2
    if args.scenario is not None and args.scenario not in SCENARIOS:
        print(f"stnet simulate: unknown scenario {args.scenario!r}; expected one of {', '.join(SCENARIOS)}",
              file=sys.stderr)
        return 2
    options = {"rt60": args.rt60, "snr_db": args.snr, "voice": args.voice, "video": args.video, "rig": args.rig,
               "shutter": args.shutter, "max_order": args.max_order, "workers": args.workers,
               "progress": not args.no_progress and not args.json, "overwrite": args.overwrite,
               "cameras": args.cameras.split(",") if args.cameras else None}
    start = time.perf_counter()
    try:
        if args.split:
            paths = simulate_split(args.split, args.out, **options)
        else:
            paths = [simulate(args.scenario, args.seed, args.out, args.duration, name=args.name,
                              conditions=args.condition, **options)]
    except (ValueError, FileExistsError, FileNotFoundError, RuntimeError) as exc:
        print(f"stnet simulate: {exc}", file=sys.stderr)
        return 1
    elapsed = time.perf_counter() - start
    if args.json:
        summary = {"sequences": [_summary(p) for p in paths], "elapsed_s": round(elapsed, 3)}
        print(to_json(summary, indent=2, sort_keys=True))
    else:
        for p in paths:
            print(p)
    return 0


def _summary(path: Path) -> dict:
    """What one simulated sequence holds, from its sidecar description."""
    description = json.loads(next(path.glob("*_simulation.json")).read_text())
    return {"path": str(path), **description}


def _list(as_json: bool) -> int:
    if as_json:
        print(to_json({"scenarios": {n: f.__doc__.splitlines()[0] for n, f in SCENARIOS.items()},
                          "conditions": {c.name: {"modality": c.modality, "summary": c.summary}
                                         for c in CONDITIONS.values()},
                          "presets": {n: list(names) for n, names in PRESETS.items()},
                          "splits": {n: [e._asdict() for e in entries] for n, entries in SPLITS.items()}}, indent=2))
        return 0
    print("scenarios:")
    for name, fn in SCENARIOS.items():
        print(f"  {name:20s}{fn.__doc__.splitlines()[0]}")
    print("conditions:")
    for c in CONDITIONS.values():
        print(f"  {c.name:20s}{c.modality}: {c.summary}")
    for name, names in PRESETS.items():
        print(f"  {name:20s}{' + '.join(names)}")
    print("splits (scenario/seed/duration s[/conditions]):")
    for name, entries in SPLITS.items():
        print(f"  {name}: " + ", ".join(f"{e.scenario}/{e.seed}/{e.duration:g}" + "".join(f"/{c}" for c in e.conditions)
                                        for e in entries))
    return 0
