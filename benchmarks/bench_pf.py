"""Speed of the audio-visual particle filter `pf` beside OpenCV's CSRT on the same simulated frames.

Simulates a seated talker (`sot-sit`, one person) and a conversation (`mot-sit`, two) on cam1 (default
settings, ``--seconds`` long) into a temporary folder, then times whole runs from the ground-truth initial
boxes: `track_pf` with ``--particles`` per speaker, and CSRT per speaker. Frame decoding is included in
both (they read the same JPEG frames). Reported: the median of ``--repeat`` runs as frames/s, and
pf's time over CSRT's.

    python -m benchmarks.bench_pf [--seconds 4] [--particles 300] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

from benchmarks._timing import run_times
from stnet.baselines.csrt import track_csrt
from stnet.baselines.pf import PFConfig, track_pf
from stnet.data.av163 import read_av163_sequence
from stnet.sim import simulate
from stnet.tracker import initial_boxes

CAM = "cam1"


def _csrt(sequence) -> None:
    for person, (first, box) in initial_boxes(sequence, CAM).items():
        frames = (sequence.frame(CAM, i) for i in range(first, sequence.num_frames(CAM)))
        track_csrt(frames, sequence.frame_times(CAM)[first:], box, person, first)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--particles", type=int, default=300)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    config = PFConfig(particles=args.particles)
    print(f"{args.seconds:g} s scenes on {CAM}, {args.particles} particles per speaker, median of {args.repeat} runs")
    print("| scene | speakers | pf frames/s | CSRT frames/s | pf time / CSRT time |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for scenario in ("sot-sit", "mot-sit"):
            folder = simulate(scenario, 7, Path(tmp), args.seconds, cameras=[CAM], progress=False)
            seq = read_av163_sequence(folder)
            boxes = initial_boxes(seq, CAM)
            frames = seq.num_frames(CAM)
            pf = statistics.median(run_times(lambda s=seq, b=boxes: track_pf(s, CAM, b, config), args.repeat))
            csrt = statistics.median(run_times(lambda s=seq: _csrt(s), args.repeat))
            print(f"| {scenario} | {len(boxes)} | {frames / pf:.1f} | {frames / csrt:.1f} | {pf / csrt:.2f} |")


if __name__ == "__main__":
    main()
