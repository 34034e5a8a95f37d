"""Cost of telling speakers apart by their clothes (`TrackerConfig.colour_margin`) on a two-person scene.

The shipped weights track the speakers of one camera of a two-person scene with the default
`colour_margin` and with it off (0), the two alternated `--repeats` times in one process so that other
jobs on the cores slow both alike; each run is timed over the whole view. Reported: the median time per
frame, the frames/s it gives, the ratio to the run without colours, and how many frames re-acquired a
speaker ("reacquire": each is a whole-image scan that found someone). Default scene: mot-occlude at seed
5305, 10 s, simulated into a temporary folder (a validation seed: the stray walker of docs/tracker.md).

    python -m benchmarks.bench_identity [SEQUENCE] [--camera cam1] [--repeats 3] [--threads 2]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import torch

from stnet.data.av163 import read_av163_sequence
from stnet.model import load_model
from stnet.sim import simulate
from stnet.tracker import TrackerConfig, track_sequence


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sequence", nargs="?", help="an AV16.3-layout folder with two or more people (default: simulated)")
    p.add_argument("--camera", default="cam1")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.sequence or simulate("mot-occlude", 5305, tmp, duration=10, progress=False)
        sequence = read_av163_sequence(folder)
        model = load_model()
        on = TrackerConfig.for_model(model)
        configs = {"colour off": TrackerConfig.for_model(model, colour_margin=0.0),
                   f"colour_margin {on.colour_margin}": on}
        times: dict[str, list[float]] = {name: [] for name in configs}
        scans: dict[str, int] = {}
        frames = len(sequence.frame_times(args.camera))
        for _ in range(args.repeats):
            for name, config in configs.items():
                t0 = time.perf_counter()
                tracks = track_sequence(model, sequence, args.camera, config=config, progress=False)
                times[name].append((time.perf_counter() - t0) / frames)
                scans[name] = sum("reacquire" in s for t in tracks for s in t.state)
    base = statistics.median(times["colour off"])
    print(f"{sequence.name} {args.camera}: {frames} frames, {args.threads} torch threads, {args.repeats} runs each\n")
    print("| tracker | ms per frame, median (fastest) | frames/s | ratio to colour off | frames that re-acquired |")
    print("|---|---|---|---|---|")
    for name, ts in times.items():
        median = statistics.median(ts)
        print(f"| {name} | {1e3 * median:.1f} ({1e3 * min(ts):.1f}) | {1 / median:.1f} | {median / base:.2f} | "
              f"{scans[name]} |")


if __name__ == "__main__":
    main()
