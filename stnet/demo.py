"""`stnet demo`: the built-in AV16.3 rig, its full-image sampling grid back-projected at the paper's depth
planes, and a picture of cameras, arrays and planes in the room.

Until the tracker lands this is the most useful thing the toolkit does end to end on a fresh install:
everything the acoustic maps stand on (calibration, 0-based pixels, lens distortion, depth planes, room
mask), checked against the corpus's own ground truth by the test suite.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import avgeom
from avgeom.maps import av163_depths

from .viz import plot_rig

DEFAULT_OUT = "demo-output"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the built-in demonstration on the AV16.3 rig",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=DEFAULT_OUT, help=f"output folder (default: {DEFAULT_OUT})")
    p.add_argument("--sequence", default="seq24", help="whose depth lists to use (default: seq24)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> dict:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rig = avgeom.load_rig("av16.3")
    summary: dict = {"rig": "av16.3", "sequence": args.sequence, "cameras": {}}
    depths = {}
    for name, cam in rig.cameras.items():
        d = av163_depths(args.sequence, name)
        depths[name] = d.tolist()
        grid = avgeom.image_grid(cam.width, cam.height)
        points = cam.depth_planes(grid, d)  # (9, 96, 120, 3)
        inside = rig.in_room(points)
        summary["cameras"][name] = {
            "centre_m": [round(v, 4) for v in cam.center.tolist()],
            "depths_m": [round(v, 4) for v in depths[name]],
            "grid": list(grid.shape[:2]),
            "points_in_room_per_plane": inside.flatten(1).sum(1).tolist(),
            "plane_centre_m": [[round(v, 3) for v in p] for p in points[:, 48, 60].tolist()],
        }
    picture = plot_rig(rig, depths, out / "rig.png", title=f"AV16.3 rig, {args.sequence} depth planes")
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    summary["files"] = [str(picture), str(out / "summary.json")]
    summary["seconds"] = round(time.perf_counter() - t0, 2)
    if not args.json:
        _print_table(summary)
    return summary


def _print_table(summary: dict) -> None:
    print(f"AV16.3 rig: {len(summary['cameras'])} cameras, 16 microphones; depth planes of {summary['sequence']}")
    print("| camera | centre (m) | depths (m) | grid | grid points in the room box per plane |")
    print("|---|---|---|---|---|")
    for name, c in summary["cameras"].items():
        print(f"| {name} | {tuple(c['centre_m'])} | {c['depths_m'][0]:.2f} … {c['depths_m'][-1]:.2f} "
              f"({len(c['depths_m'])}) | {c['grid'][1]}x{c['grid'][0]} | {c['points_in_room_per_plane']} |")
    print(f"wrote {', '.join(summary['files'])} in {summary['seconds']} s")


__all__ = ["add_parser", "run"]
