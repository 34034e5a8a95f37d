"""`stnet calibrate`: measure a set of weights' thresholds θ1, θ2 (template update / reset on the quality q)
and θv (the visual observation's score) on validation scenes, and write the weights with them
(`stnet.calibration`). `stnet track`, `stnet eval` and `stnet demo` then use them by default
(`--thresholds paper` for the paper's). Calibrate on training or validation scenes, never on a test split.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..calibration import calibrate, save_calibrated
from ..model import SHIPPED_WEIGHTS, load_model, read_checkpoint
from .eval import load_sources


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="measure the weights' thresholds on validation scenes and store them",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example: stnet calibrate av16.3-sim:train --out runs/lite/calibrated.safetensors")
    p.add_argument("sources", nargs="*", default=["av16.3-sim:train"], metavar="SOURCE",
                   help="split names or sequence folders (default: av16.3-sim:train)")
    p.add_argument("--weights", help="checkpoint to calibrate (default: the shipped weights)")
    p.add_argument("--out", required=True, help="checkpoint file to write (may be --weights itself)")
    p.add_argument("--cameras", help="comma-separated cameras (default: every camera of each sequence)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> dict:
    out = Path(args.out)
    if out.is_dir() or out.suffix != ".safetensors":
        raise ValueError(f"--out {out}: expected a .safetensors file path, not a folder")
    if not out.parent.is_dir():
        raise ValueError(f"--out {out}: the folder {out.parent} does not exist")
    source = Path(args.weights) if args.weights else SHIPPED_WEIGHTS
    model = load_model(source)
    metadata = read_checkpoint(source)[0]["metadata"]
    sequences = load_sources(args.sources)
    result = calibrate(model, sequences, args.cameras.split(",") if args.cameras else None)
    save_calibrated(model, result, out, metadata)
    summary = {"weights": str(source), "out": str(out), **result._asdict()}
    if not args.json:
        print(f"θ1 {result.theta1:.4f}, θ2 {result.theta2:.4f}, θv {result.theta_v:.4f} from {result.instances} "
              f"instances on {len(result.views)} views ({100 * result.lost_share:.1f} % lost); wrote {out}")
    return summary
