"""Compare the ray depth's noise levels on validation scenes: `python -m benchmarks.tune_depth`

The 3D track of each speaker (`stnet.depth.DepthTrack`) is fed by the tracker with one pooled GCC, the
tracked pixel and the time per frame, and its output does not change the 2D tracking. So the tracker
runs once per (sequence, camera) with the shipped weights and its defaults, those inputs are recorded
(`--cache`, one file per view), and each variant replays them through a fresh `DepthTrack` with its
`KalmanNoise` levels: seconds per variant instead of a tracker run. A variant is NAME=FIELD:VALUE,...
(fields of `stnet.kalman.KalmanNoise`, starting from the tracker's). Printed: the single-camera 3D MAE
(m, against each speaker's own ground-truth mouth on its visible frames) per view and variant, then the
means by scene kind and camera. Tune on training-split scenes only, never on a test split.

    python -m benchmarks.tune_depth data/validation --variant strict=min_confidence:6,full_confidence:6
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
from unittest import mock

import numpy as np
import torch

import stnet.tracker
from avgeom import AcousticSetup
from benchmarks._cache import cached
from benchmarks.tune_tracker import parse_changes
from stnet.commands.eval import load_sources, select_views
from stnet.depth import DepthTrack
from stnet.evaluate import ground_truth
from stnet.kalman import KalmanNoise
from stnet.model import load_model
from stnet.tracker import TrackerConfig, track_sequence


class _Recording(DepthTrack):
    """A `DepthTrack` that keeps every update's inputs: [(pooled gcc, uv (2,), t s)]."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.inputs: list[tuple] = []

    def update(self, gcc, uv, t):
        self.inputs.append((gcc.clone(), torch.as_tensor(uv, dtype=torch.float64).numpy().copy(), float(t)))
        return super().update(gcc, uv, t)


def record(model, sequence, cam: str, config: TrackerConfig) -> dict[str, list[tuple]]:
    """{speaker: its 3D track's inputs} of one tracker run on (sequence, cam)."""
    seen: dict[str, stnet.tracker.StreamingTracker] = {}
    with mock.patch.object(stnet.tracker, "DepthTrack", _Recording):
        track_sequence(model, sequence, cam, config=config, progress=False,
                       on_frame=lambda _, tracker: seen.setdefault("tracker", tracker))
    return {name: s.track3d.inputs for name, s in seen["tracker"].speakers.items() if s.track3d is not None}


def replay(inputs: list[tuple], sequence, cam: str, setup: AcousticSetup, config: TrackerConfig,
           noise: KalmanNoise) -> list[np.ndarray]:
    """The source positions (3,) m of a new `DepthTrack` with `noise` fed `inputs`, with the tracker's
    z offset; `setup`: the sequence rig's `AcousticSetup`."""
    rig = sequence.rig
    track = DepthTrack(rig.cameras[cam], setup, rig.source_box, (0.0, 0.0, config.mouth_offset_m), noise)
    return [track.update(gcc, uv, t)[0] + np.array([0.0, 0.0, config.z_offset_m]) for gcc, uv, t in inputs]


def parse_variant(text: str, base: KalmanNoise) -> tuple[str, KalmanNoise]:
    """NAME=FIELD:VALUE,... -> (NAME, `base` with those fields)."""
    name, changes = parse_changes(text, KalmanNoise)
    return name, dataclasses.replace(base, **changes)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sources", nargs="+", help="splits or sequence folders (training-split scenes only)")
    p.add_argument("--variant", action="append", default=[], help="NAME=FIELD:VALUE,... (repeatable)")
    p.add_argument("--cameras", help="comma-separated cameras (default: all)")
    p.add_argument("--cache", type=Path, default=Path("runs/depth-inputs"),
                   help="folder of the recorded inputs, one file per view (reused when present)")
    args = p.parse_args()
    model = load_model(None)
    config = TrackerConfig.for_model(model)
    variants = [("default", config.kalman)] + [parse_variant(v, config.kalman) for v in args.variant]
    cameras = args.cameras.split(",") if args.cameras else None
    rows = []
    print("| view | " + " | ".join(name for name, _ in variants) + " |")
    print("|---|" + "---|" * len(variants))
    for seq, cam in select_views(load_sources(args.sources), cameras, False):
        inputs = cached(args.cache / f"{seq.name}-{cam}.pkl", record, model, seq, cam, config)
        truth, times, setup = ground_truth(seq, cam), seq.frame_times(cam), AcousticSetup.from_rig(seq.rig)
        errors = []
        for _, noise in variants:
            e = []
            for speaker, speaker_inputs in inputs.items():
                k = truth.persons.index(speaker)
                replayed = replay(speaker_inputs, seq, cam, setup, config, noise)
                for (_, _, t), xyz in zip(speaker_inputs, replayed, strict=True):
                    g = truth.xyz[int(np.argmin(np.abs(times - t))), k]
                    if np.isfinite(g).all():
                        e.append(float(np.linalg.norm(xyz - g)))
            errors.append(float(np.mean(e)) if e else math.nan)
        rows.append((seq.name, cam, errors))
        print(f"| {seq.name} {cam} | " + " | ".join(f"{x:.3f}" for x in errors) + " |", flush=True)
    print_means(rows, [name for name, _ in variants], 4)


def print_means(rows: list[tuple[str, str, list[float]]], names: list[str], digits: int) -> None:
    """The table of the mean per variant over the views [(sequence, camera, one value per variant)] of
    each scene kind (the sequence name without its seed), each camera, and all."""
    print("\n| views | n | " + " | ".join(names) + " |")
    print("|---|---|" + "---|" * len(names))
    kinds = sorted({name.rsplit("-", 1)[0] for name, _, _ in rows})
    groups = [(kind, [r for r in rows if r[0].rsplit("-", 1)[0] == kind]) for kind in kinds]
    groups += [(c, [r for r in rows if r[1] == c]) for c in sorted({r[1] for r in rows})] + [("all", rows)]
    for label, group in groups:
        means = np.nanmean(np.array([r[2] for r in group]), axis=0)
        print(f"| {label} | {len(group)} | " + " | ".join(f"{m:.{digits}f}" for m in means) + " |")


if __name__ == "__main__":
    main()
