"""Cost of the audio depth per speaker and frame (`stnet.depth`), beside the tracker's whole frame.

One speaker-frame of the ray-depth 3D output: pool the chosen GCC frames, resample them (`PooledGCF`),
search the ray (2 cm steps over the source box, then 1 mm with the exact GCF), refine the 3D peak next
to the ray, and one Kalman predict + update (`DepthTrack.update`). The GCC is that of a white-noise talker
in free field on the AV16.3 rig, 15 audio frames. Beside it, in the same run: the tracker's whole frame
(`bench_tracker.bench`, `lite` preset with random weights) for one and two speakers with the paper's
D_kmax and with the ray depth. That benchmark's audio is incoherent noise, which the ray search does not
trust, so its "ray" rows skip the 3D refinement; the "ray, talking" rows add, per speaker, the whole
update with a talker (refinement included) to the D_kmax frame: the cost while everyone talks.

With `--baseline REV`, the `stnet/depth.py` of that git revision (from a temporary worktree) is timed
beside today's in the same process, call for call alternated (so that other jobs on the cores slow
both alike), and the two are checked to give the same depth and 3D peak.

    python -m benchmarks.bench_depth [--threads 2] [--frames 50] [--baseline REV]
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import time
from pathlib import Path
from types import ModuleType

import numpy as np
import torch

import avgeom
import stnet.depth
from avgeom import AcousticSetup, Framing
from benchmarks._baseline import checkout_of, load_average
from benchmarks._timing import run_times
from benchmarks.bench_tracker import bench
from stnet.depth import DepthTrack, PooledGCF, pooled_gcc, ray_depth, refine_peak
from stnet.model import STNet

CAM = "cam1"


def _talker_gcc(rig: avgeom.Rig, point: np.ndarray, seed: int = 0) -> torch.Tensor:
    """GCC (15, P, width) of 15 audio frames of white noise from `point`, exact delays, free field."""
    framing = Framing.from_seconds(rig.fs)
    n = framing.hop * 16 + framing.length
    delays = np.linalg.norm(rig.mics.positions.numpy() - point, axis=1) / 340.0 * rig.fs
    s = np.random.default_rng(seed).standard_normal(n)
    f = np.fft.rfftfreq(n)
    x = np.fft.irfft(np.fft.rfft(s) * np.exp(-2j * np.pi * f * (delays - delays.min())[:, None]), n=n)
    return AcousticSetup.from_rig(rig).gcc(framing.frames(torch.from_numpy(x.astype(np.float32)))[-15:]).double()


def depth_parts(frames: int) -> dict[str, float]:
    """Median ms of each part of one speaker-frame, and of the whole `DepthTrack.update`."""
    rig = avgeom.load_rig("av16.3")
    camera, setup, box = rig.cameras[CAM], AcousticSetup.from_rig(rig), rig.source_box
    uv = np.array([170.0, 120.0])
    gcc = _talker_gcc(rig, camera.backproject(uv, np.float64(2.8)))
    chosen = [14, 9, 3]
    pooled = pooled_gcc(gcc, chosen)
    field = PooledGCF(pooled, setup)
    found = ray_depth(field, camera, uv, box)
    track = DepthTrack(camera, setup, box)
    clock = iter(range(10**9))
    parts = {
        "pool": lambda: pooled_gcc(gcc, chosen),
        "resample": lambda: PooledGCF(pooled, setup),
        "ray search": lambda: ray_depth(field, camera, uv, box),
        "3D refine": lambda: refine_peak(field, found.point, box),
        "whole update": lambda: track.update(pooled, uv, 0.04 * next(clock)),
    }
    return {name: 1e3 * statistics.median(run_times(fn, frames)) for name, fn in parts.items()}


def _module_of(path: Path) -> ModuleType:
    """`stnet/depth.py` of another checkout as a module of the installed `stnet` package."""
    spec = importlib.util.spec_from_file_location("stnet._baseline_depth", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    module.__package__ = "stnet"
    spec.loader.exec_module(module)
    return module


def beside_baseline(baseline: ModuleType, calls: int) -> None:
    """Median ms of the ray search, the 3D refinement and the whole update, baseline and today's alternated."""
    rig = avgeom.load_rig("av16.3")
    camera, setup, box = rig.cameras[CAM], AcousticSetup.from_rig(rig), rig.source_box
    uv = np.array([170.0, 120.0])
    pooled = pooled_gcc(_talker_gcc(rig, camera.backproject(uv, np.float64(2.8))), [14, 9, 3])
    sides = []
    for module in (baseline, stnet.depth):
        field = module.PooledGCF(pooled, setup)
        found = module.ray_depth(field, camera, uv, box)
        track, clock = module.DepthTrack(camera, setup, box), iter(range(10**9))
        sides.append({"ray search": lambda m=module, f=field: m.ray_depth(f, camera, uv, box),
                      "3D refine": lambda m=module, f=field, p=found.point: m.refine_peak(f, p, box),
                      "whole update": lambda t=track, c=clock: t.update(pooled, uv, 0.04 * next(c)),
                      "result": (found.depth, module.refine_peak(field, found.point, box)[0])})
    print(f"\n| beside the baseline, one speaker-frame ({calls} calls each, alternated; load {load_average()}) "
          "| baseline ms | today ms | today / baseline |")
    print("|---|---|---|---|")
    for name in ("ray search", "3D refine", "whole update"):
        times: list[list[float]] = [[], []]
        for _ in range(calls):
            for k, side in enumerate(sides):
                t0 = time.perf_counter()
                side[name]()
                times[k].append(time.perf_counter() - t0)
        base, ours = (1e3 * statistics.median(t) for t in times)
        print(f"| {name} | {base:.2f} | {ours:.2f} | {ours / base:.2f} |")
    (d0, p0), (d1, p1) = (side["result"] for side in sides)
    print(f"same depth: {abs(d0 - d1) < 1e-9}, same 3D peak: {bool(np.allclose(p0, p1, atol=1e-9))}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--frames", type=int, default=50)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--baseline", default=None, metavar="REV",
                        help="also time the stnet/depth.py of this git revision beside today's")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    print(f"{args.threads} threads, medians over {args.frames} calls")
    print("| audio depth, one speaker-frame | ms |")
    print("|---|---|")
    parts = depth_parts(args.frames)
    for name, ms in parts.items():
        print(f"| {name} | {ms:.2f} |")
    if args.baseline:
        with checkout_of(args.baseline) as tree:
            beside_baseline(_module_of(tree / "stnet" / "depth.py"), args.frames)
    model = STNet("lite")
    print("\n| speakers | depth | per frame median (min), ms | frames/s |")
    print("|---|---|---|---|")
    for n in (1, 2):
        frame = {}
        for depth in ("dkmax", "ray"):
            r = bench(model, n, args.frames, args.warmup, "on" if n > 1 else "off", depth)
            frame[depth] = r["median_ms"]
            print(f"| {n} | {depth} | {r['median_ms']:.1f} ({r['min_ms']:.1f}) | {r['fps']:.1f} |")
        talking = frame["dkmax"] + n * parts["whole update"]
        print(f"| {n} | ray, talking | {talking:.1f} (estimate) | {1e3 / talking:.1f} |")


if __name__ == "__main__":
    main()
