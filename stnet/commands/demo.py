"""`stnet demo`: a short two-speaker scene simulated on the real AV16.3 rig, both speakers tracked with
the shipped weights, the paper's metrics for STNet and the baselines, and every output a user gets: the
CSV/JSON tracks, the plots (trajectories, error over time, acoustic maps), an MP4 overlay with the acoustic
maps, and a picture of the rig with its depth planes (docs/outputs.md). Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from tqdm import tqdm

import avgeom

from ..atomic import staged_files, write_text
from ..data import read_av163_sequence
from ..evaluate import METHODS, method_legend, metrics_document, run_method, score, tables
from ..model import load_model
from ..sim import simulate
from ..strict_json import to_json
from ..tracker import TrackerConfig, track_sequence
from ..viz import plot_rig
from .track import map_recorder, write_outputs

DEFAULT_OUT = "demo-output"
MAX_DURATION_S = 60.0
"""The longest demonstration scene, seconds (its audio and frames are simulated in memory)."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the built-in demonstration on the AV16.3 rig",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=DEFAULT_OUT, help=f"output folder (default: {DEFAULT_OUT})")
    p.add_argument("--sequence", default="seq24", help="whose depth lists to draw (default: seq24)")
    p.add_argument("--camera", default="cam1", help="camera to track on (default: cam1)")
    p.add_argument("--duration", type=float, default=6.0, help="seconds of simulated scene (default: 6, at most 60)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> dict:
    if not 0 < args.duration <= MAX_DURATION_S:  # the scene is held in memory: the user's number is bounded
        raise ValueError(f"--duration: expected seconds in (0, {MAX_DURATION_S:g}], got {args.duration:g}")
    final = Path(args.out)
    with staged_files(final, "--out") as out:  # --out checked first; a failure leaves no partial output
        summary = _demo(args, out, final)
    if not args.json:
        print(f"wrote {len(summary['files'])} files to {final}/ in {summary['seconds']} s")
    return summary


def _demo(args: argparse.Namespace, out: Path, final: Path) -> dict:
    """`run` with the outputs written to `out`, named in the summary by their place in `final`."""
    t0 = time.perf_counter()

    def step(n: int, what: str) -> None:  # progress on stderr: stdout stays the table (or the --json summary)
        print(f"[{time.perf_counter() - t0:5.1f} s] {n}/4 {what}", file=sys.stderr, flush=True)

    step(1, "the AV16.3 rig and its depth planes")
    rig = avgeom.load_rig("av16.3")
    if avgeom.sequence_key(args.sequence) not in rig.sessions:  # rig.depths would fall back to seq24's lists
        raise ValueError(f"--sequence {args.sequence}: not an AV16.3 sequence; expected one of "
                         f"{', '.join(sorted(rig.sessions))}")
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
    files = [plot_rig(rig, depths, out / "rig.png", title=f"AV16.3 rig, {args.sequence} depth planes")]
    # a two-speaker scene, tracked with the shipped weights and scored like the paper
    step(2, f"simulating a {args.duration:g} s two-speaker scene (mot-cross, seed 7) on {args.camera}")
    folder = simulate("mot-cross", 7, out / "scene", args.duration, cameras=[args.camera], workers=1,
                      progress=True, overwrite=True)
    sequence = read_av163_sequence(folder)
    model = load_model(None)
    step(3, "tracking both speakers with the shipped weights; plots and the video with its acoustic maps")
    recorder = map_recorder(sequence, args.camera, None, every_frame=True)
    config = TrackerConfig.for_model(model)
    tracks = track_sequence(model, sequence, args.camera, config=config, on_frame=recorder)
    files += write_outputs(sequence, args.camera, tracks, out, video=True, recorder=recorder, video_maps=True,
                           thresholds=(config.theta1, config.theta2))
    others = [m for m in METHODS if m != "stnet"]
    step(4, f"the baselines ({', '.join(others)}) and the paper's metrics")
    rows = [score(sequence, args.camera, tracks, "stnet")]
    for m in tqdm(others, desc="baselines", unit="method", file=sys.stderr):
        rows.append(score(sequence, args.camera, run_method(m, model, sequence, args.camera), m))
    table = tables(rows) + "\n" + method_legend(rows)
    files.append(write_text(out / "metrics.md", table + "\n"))
    files.append(write_text(out / "metrics.json", to_json(metrics_document(rows), indent=1) + "\n"))
    summary.update(metrics=rows, scene=str(final / folder.relative_to(out)), verdict=verdict(rows))
    summary["files"] = [str(final / Path(f).relative_to(out)) for f in [*files, out / "summary.json"]]
    summary["seconds"] = round(time.perf_counter() - t0, 2)
    write_text(out / "summary.json", to_json(summary, indent=1) + "\n")  # last: after scoring, with the time
    if not args.json:
        _print_table(summary)
        print(table)
        print(summary["verdict"])
    return summary


def verdict(rows: list[dict]) -> str:
    """One line comparing STNet with CSRT on the demo scene: MOTA, identity switches and 2D MAE."""
    by = {r["method"]: r for r in rows}
    s, c = by["stnet"], by["csrt"]
    better = (s["mota"], -s["ids"], -s["mae_px"]) >= (c["mota"], -c["ids"], -c["mae_px"])
    return (f"verdict: STNet {'matches or beats' if better else 'loses to'} CSRT on this scene: MOTA "
            f"{s['mota']:.1f} vs {c['mota']:.1f}, identity switches {s['ids']} vs {c['ids']}, MAE "
            f"{s['mae_px']:.1f} vs {c['mae_px']:.1f} px")


def _print_table(summary: dict) -> None:
    print(f"AV16.3 rig: {len(summary['cameras'])} cameras, 16 microphones; depth planes of {summary['sequence']}")
    print("| camera | centre (m) | depths (m) | grid | grid points in the room box per plane |")
    print("|---|---|---|---|---|")
    for name, c in summary["cameras"].items():
        print(f"| {name} | {tuple(c['centre_m'])} | {c['depths_m'][0]:.2f} … {c['depths_m'][-1]:.2f} "
              f"({len(c['depths_m'])}) | {c['grid'][1]}x{c['grid'][0]} | {c['points_in_room_per_plane']} |")

