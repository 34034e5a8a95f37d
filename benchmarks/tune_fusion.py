"""Compare multi-camera fusion settings on validation scenes: `python -m benchmarks.tune_fusion`

The fusion (`stnet.multicam.fuse`) takes the trackers' per-camera tracks and nothing else, so each
sequence's cameras are tracked once with the default tracker (`track_sequence`, one camera at a time)
and the tracks are kept in `--cache` (one pickle file per sequence name, made with the shipped weights
and default tracker: empty the folder when either changes, and read only files this command wrote);
every variant then re-fuses them in seconds. Without feedback, `track_cameras` gives exactly
these fused tracks (tested); feedback changes the trackers themselves and is compared with
`benchmarks.tune_tracker --fuse`. Each variant is a `FusionConfig` override written
NAME=FIELD:VALUE[,FIELD:VALUE...] (tuples as A+B+C). Tune on training-split and validation scenes only,
never on a test split. Prints each view's MOTA (or SOT MAE) per variant beside the camera's own, and a
table of the averages; --json writes every row.

    python -m benchmarks.tune_fusion data/validation6 --variant old=drop_tags:clamped+bad-frame,sigma_audio_single:0.3
"""

from __future__ import annotations

import argparse
from pathlib import Path

from benchmarks._cache import cached
from benchmarks.tune_tracker import mean_column, parse_changes, print_table
from stnet.commands.eval import load_sources
from stnet.data import Sequence
from stnet.evaluate import ground_truth, score
from stnet.model import STNet, load_model
from stnet.multicam import FusionConfig, fuse
from stnet.tracker import TrackerConfig, track_sequence
from stnet.tracks import Track


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sources", nargs="*", default=["av16.3-sim:train"], help="splits or sequence folders")
    p.add_argument("--variant", action="append", default=[], help="NAME=FIELD:VALUE,... of FusionConfig (repeatable)")
    p.add_argument("--cache", type=Path, default=Path("runs/fusion-inputs"),
                   help="folder of the per-camera tracks (made on first use)")
    p.add_argument("--json", help="write every row to this file")
    args = p.parse_args()
    variants = [("default", FusionConfig())]
    for text in args.variant:
        name, changes = parse_changes(text, FusionConfig)
        try:
            variants.append((name, FusionConfig(**changes)))
        except ValueError as error:
            raise SystemExit(f"--variant {text}: {error}") from None
    model = load_model()
    config = TrackerConfig.for_model(model)
    rows = []
    for seq in load_sources(args.sources):
        tracks = cached(args.cache / f"{seq.name}.pkl", track_cameras_alone, model, seq, config)
        times = {c: seq.frame_times(c) for c in tracks}
        fused = {name: fuse(tracks, seq.rig, times, cfg, z_offset_m=config.z_offset_m) for name, cfg in variants}
        for cam in tracks:
            truth = ground_truth(seq, cam)
            view = [score(seq, cam, tracks[cam], "own", truth)]
            view += [score(seq, cam, result.per_camera[cam], name, truth) for name, result in fused.items()]
            rows += view
            key = "mota" if view[0]["persons"] > 1 else "mae_px"
            print(f"{seq.name} {cam} {key}: " + ", ".join(f"{r['method']} {r[key]:.2f}" for r in view), flush=True)
    print_table(rows, {
        "views": lambda mine, sot, mot: str(len(mine)),
        "SOT MAE px": mean_column("sot", "mae_px", 2), "SOT 3D m": mean_column("sot", "mae_3d_m", 3),
        "MOT MAE px": mean_column("mot", "mae_px", 2), "MOTA": mean_column("mot", "mota", 2),
        "MOT 3D m": mean_column("mot", "mae_3d_m", 3)}, args.json, first="tracks")


def track_cameras_alone(model: STNet, seq: Sequence, config: TrackerConfig) -> dict[str, list[Track]]:
    """Every camera of `seq` tracked on its own: {camera: [Track]}."""
    return {c: track_sequence(model, seq, c, config=config, progress=False) for c in seq.cameras}


if __name__ == "__main__":
    main()
