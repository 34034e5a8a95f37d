"""`stnet demo`: a short two-speaker scene simulated on the real AV16.3 rig, both speakers tracked with
the shipped weights, the paper's metrics for STNet and the baselines, and every output a user gets: the
CSV/JSON tracks, a trajectory plot, an MP4 overlay, and a picture of the rig with its depth planes.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import avgeom

from ..atomic import write_text
from ..data import read_av163_sequence
from ..evaluate import METHODS, run_method, score, tables
from ..model import load_model
from ..sim import simulate
from ..tracker import track_sequence
from ..viz import plot_rig
from .track import write_outputs

DEFAULT_OUT = "demo-output"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the built-in demonstration on the AV16.3 rig",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=DEFAULT_OUT, help=f"output folder (default: {DEFAULT_OUT})")
    p.add_argument("--sequence", default="seq24", help="whose depth lists to draw (default: seq24)")
    p.add_argument("--camera", default="cam1", help="camera to track on (default: cam1)")
    p.add_argument("--duration", type=float, default=6.0, help="seconds of simulated scene (default: 6)")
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
        d = rig.depths(args.sequence, name)
        depths[name] = d.tolist()
        grid = avgeom.image_grid(cam.width, cam.height)
        points = cam.depth_planes(grid, d)  # (9, 96, 120, 3)
        inside = rig.in_source_box(points)
        summary["cameras"][name] = {
            "centre_m": [round(v, 4) for v in cam.center.tolist()],
            "depths_m": [round(v, 4) for v in depths[name]],
            "grid": list(grid.shape[:2]),
            "points_in_room_per_plane": inside.flatten(1).sum(1).tolist(),
            "plane_centre_m": [[round(v, 3) for v in p] for p in points[:, 48, 60].tolist()],
        }
    picture = plot_rig(rig, depths, out / "rig.png", title=f"AV16.3 rig, {args.sequence} depth planes")
    write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    files = [picture, out / "summary.json"]
    # a two-speaker scene, tracked with the shipped weights and scored like the paper
    folder = simulate("mot-cross", 7, out / "scene", args.duration, cameras=[args.camera], workers=1,
                      progress=False, overwrite=True)
    sequence = read_av163_sequence(folder)
    model = load_model(None)
    tracks = track_sequence(model, sequence, args.camera, progress=False)
    files += write_outputs(sequence, args.camera, tracks, out, video=True)
    rows = [score(sequence, args.camera, tracks, "stnet")] + [
        score(sequence, args.camera, run_method(m, model, sequence, args.camera), m) for m in METHODS if m != "stnet"]
    table = tables(rows)
    write_text(out / "metrics.md", table + "\n")
    write_text(out / "metrics.json", json.dumps(rows, indent=1, default=str) + "\n")
    summary.update(metrics=rows, scene=str(folder))
    summary["files"] = [str(f) for f in [*files, out / "metrics.md", out / "metrics.json"]]
    summary["seconds"] = round(time.perf_counter() - t0, 2)
    if not args.json:
        _print_table(summary)
        print(table)
        print(f"wrote {len(summary['files'])} files to {out}/ in {summary['seconds']} s")
    return summary


def _print_table(summary: dict) -> None:
    print(f"AV16.3 rig: {len(summary['cameras'])} cameras, 16 microphones; depth planes of {summary['sequence']}")
    print("| camera | centre (m) | depths (m) | grid | grid points in the room box per plane |")
    print("|---|---|---|---|---|")
    for name, c in summary["cameras"].items():
        print(f"| {name} | {tuple(c['centre_m'])} | {c['depths_m'][0]:.2f} … {c['depths_m'][-1]:.2f} "
              f"({len(c['depths_m'])}) | {c['grid'][1]}x{c['grid'][0]} | {c['points_in_room_per_plane']} |")

