"""Compare the audio-only baseline's filter levels on validation scenes: `python -m benchmarks.tune_ao`

The audio-only baseline (`stnet.baselines.track_stgcf`, method `ao`) feeds its 3D filter
(`stnet.depth.DepthTrack`, audio only) one pooled GCC, the stGCF's peak pixel and the time per frame,
and those do not depend on the filter. So each (sequence, camera) is run once, its inputs recorded
(`--cache`, one file per view), and each variant replays them through a fresh `DepthTrack` with its
`KalmanNoise` levels, starting from `AUDIO_ONLY`: a second per variant and view instead of the stGCF.
A variant is NAME=FIELD:VALUE,... Printed: the SOT 2D MAE (px, `stnet.evaluate.score`, as `stnet eval`
reports it) per view and variant, then the means by scene kind and camera. Tune on training-split and
validation scenes only, never on a test split.

    python -m benchmarks.tune_ao data/validation12 --variant stop30=accel:0.1,sigma_audio:0.1,min_confidence:6
"""

from __future__ import annotations

import argparse
from pathlib import Path
from unittest import mock

import stnet.baselines.ao
from avgeom import AcousticSetup
from benchmarks._cache import cached
from benchmarks.tune_depth import _Recording, parse_variant, print_means
from stnet.baselines.ao import filtered_estimate
from stnet.commands.eval import load_sources, select_views
from stnet.data import Sequence
from stnet.depth import DepthTrack
from stnet.evaluate import default_depths, ground_truth, score
from stnet.kalman import KalmanNoise
from stnet.tracks import Track


def record(sequence: Sequence, cam: str) -> tuple[Track, list[tuple]]:
    """The audio-only track of (sequence, cam) with today's levels, and its filter's inputs [(pooled gcc,
    peak uv (2,), t s)], one per frame with audio."""
    made: list[_Recording] = []

    class Kept(_Recording):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            made.append(self)

    with mock.patch.object(stnet.baselines.ao, "DepthTrack", Kept):
        track = stnet.baselines.ao.track_stgcf(sequence, cam, default_depths(sequence, cam))
    return track, made[0].inputs


def replay(track: Track, inputs: list[tuple], sequence: Sequence, cam: str, noise: KalmanNoise) -> Track:
    """`track` with its frames that have audio made again by a new filter of `noise` fed `inputs`."""
    camera = sequence.rig.cameras[cam]
    filt = DepthTrack(camera, AcousticSetup.from_rig(sequence.rig), sequence.rig.source_box, noise=noise,
                      ray_measures=False)
    uv, xyz, states = track.uv.copy(), track.xyz.copy(), list(track.state)
    heard = [i for i, s in enumerate(states) if s != "no-audio"]
    for i, (gcc, peak, t) in zip(heard, inputs, strict=True):
        uv[i], xyz[i], states[i] = filtered_estimate(filt, camera, gcc, peak, t)
    return Track(track.speaker, track.frames, track.times, uv, xyz, state=states)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sources", nargs="+", help="splits or sequence folders (training-split and validation scenes only)")
    p.add_argument("--variant", action="append", default=[], help="NAME=FIELD:VALUE,... (repeatable)")
    p.add_argument("--cache", type=Path, default=Path("runs/ao-inputs"),
                   help="folder of the recorded inputs, one file per view (reused when present)")
    args = p.parse_args()
    base = stnet.baselines.ao.AUDIO_ONLY
    variants = [("default", base)] + [parse_variant(v, base) for v in args.variant]
    rows = []
    print("| view | " + " | ".join(name for name, _ in variants) + " |")
    print("|---|" + "---|" * len(variants))
    for seq, cam in select_views(load_sources(args.sources), None, False):
        track, inputs = cached(args.cache / f"{seq.name}-{cam}.pkl", record, seq, cam)
        truth = ground_truth(seq, cam)
        errors = [score(seq, cam, [replay(track, inputs, seq, cam, noise)], "ao", truth)["mae_px"]
                  for _, noise in variants]
        rows.append((seq.name, cam, errors))
        print(f"| {seq.name} {cam} | " + " | ".join(f"{e:.2f}" for e in errors) + " |", flush=True)
    if not rows:
        raise SystemExit("no views: give sequence folders or splits")
    print_means(rows, [name for name, _ in variants], 2)


if __name__ == "__main__":
    main()
