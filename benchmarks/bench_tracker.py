"""Tracker speed per video frame: audio (GCC-PHAT of 2 new audio frames), crops, visual branch, vgGCF and
fusion for every speaker, template updates, 3D; one and two speakers, `lite` preset with random weights,
with each visual observer (`TrackerConfig.observer`: STNet's own, OpenCV's CSRT and KCF, and `auto`).

Frames are AV16.3-sized (360 x 288) noise images with a bright square per speaker, audio is 16-channel
white noise; frames at 25 frames/s after 0.4 s of audio. Reported: the median and fastest per-frame time
over ``--frames`` frames after ``--warmup``, the frames/s that gives, and the vgGCF and model shares
(measured by timing those calls alone on the same inputs).

    python -m benchmarks.bench_tracker [--threads 2] [--frames 50] [--speakers 1 2] [--observers stnet csrt kcf auto]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

import avgeom
from avgeom import vggcf
from benchmarks._timing import run_times
from stnet.model import STNet
from stnet.model.stnet import TemplateFeatures
from stnet.observers import OBSERVERS
from stnet.tracker import StreamingTracker, TrackerConfig

FPS, CAM = 25.0, "cam1"


def _frames(n: int, rng: np.random.Generator) -> list[np.ndarray]:
    base = rng.integers(0, 255, (288, 360, 3), dtype=np.uint8)
    out = []
    for k in range(n):
        image = base.copy()
        image[100 + k % 20: 130 + k % 20, 120 + k: 150 + k] = (250, 60, 60)
        image[140: 170, 220 - k % 30: 250 - k % 30] = (60, 240, 60)
        out.append(image)
    return out


def bench(model: STNet, speakers: int, frames: int, warmup: int, update_reset: str,
          depth: str = TrackerConfig.depth, observer: str = TrackerConfig.observer) -> dict[str, float]:
    rig = avgeom.load_rig("av16.3")
    rng = np.random.default_rng(0)
    images = _frames(warmup + frames, rng)
    fs, offset = rig.fs, 0.4
    audio = (0.1 * rng.standard_normal((16, int(fs * (offset + (warmup + frames) / FPS + 0.1))))).astype(np.float32)
    depths = rig.depths("seq08", CAM)
    config = TrackerConfig(update_reset=update_reset, depth=depth, observer=observer)  # type: ignore[arg-type]
    tracker = StreamingTracker(model, rig, CAM, depths, config)
    for s, box in zip(("p1", "p2"), ((120, 100, 30, 30), (220, 140, 30, 30)), strict=False):
        if len(tracker.speakers) < speakers:
            tracker.add_speaker(s, images[0], box)
    fed, per_frame = 0, []
    for k, image in enumerate(images):
        t = offset + k / FPS
        stop = int(t * fs)
        t0 = time.perf_counter()
        tracker.push_audio(audio[:, fed:stop])
        tracker.push_frame(image, t)
        per_frame.append(time.perf_counter() - t0)
        fed = stop
    per_frame = per_frame[warmup:]
    # the two costly parts alone, on the last frame's inputs
    gcc = tracker._gcc_window(t)[0]
    search = (120.0, 80.0, 120.0, 120.0)
    vg = run_times(lambda: [vggcf(gcc, tracker.camera, tracker.audio.setup, depths, (150, 110, 35, 35), search,
                               tracker.selection, tracker.grid_step) for _ in range(speakers)], frames)
    crops = torch.rand(speakers, 3, 120, 120) * 255
    gcf = torch.rand(speakers, 3, 40, 40) * 0.3
    with model.inference():
        z = torch.cat([tracker.speakers[s].template for s in tracker.speakers])
        net = run_times(lambda: model.fuse(model.observe(TemplateFeatures(z), crops)[0], gcf), frames)
    median = statistics.median(per_frame)
    return {"median_ms": 1e3 * median, "min_ms": 1e3 * min(per_frame), "fps": 1 / median,
            "vggcf_ms": 1e3 * statistics.median(vg), "model_ms": 1e3 * statistics.median(net)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--frames", type=int, default=50)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--speakers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--observers", nargs="+", default=list(OBSERVERS), choices=OBSERVERS)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    model = STNet("lite")
    print(f"lite preset, random weights, {args.threads} threads, {args.frames} frames after {args.warmup}")
    print("| observer | speakers | update/reset | per frame median (min), ms | frames/s | per speaker-frame, ms | "
          "vgGCF, ms | model, ms |")
    print("|---|---|---|---|---|---|---|---|")
    for observer in args.observers:
        for n in args.speakers:
            mode = "on" if n > 1 else "off"
            r = bench(model, n, args.frames, args.warmup, mode, observer=observer)
            print(f"| {observer} | {n} | {mode} | {r['median_ms']:.1f} ({r['min_ms']:.1f}) | {r['fps']:.1f} | "
                  f"{r['median_ms'] / n:.1f} | {r['vggcf_ms']:.1f} | {r['model_ms']:.1f} |")


if __name__ == "__main__":
    main()
