"""The basin of `avgeom.refine`: gradient ascent of the fractional GCF from starts a given distance off a
source. AV16.3 arrays, free-field white noise at 20 dB SNR, 4 frames, GCC at a 64 kHz lag rate; five
sources, four random start directions each. Prints a Markdown table.

    .venv/bin/python -m benchmarks.bench_localize
"""

from __future__ import annotations

import numpy as np
import torch

import avgeom
from tests._signals import source_frames

SOURCES = np.array([[0.5, 0.3, 0.6], [-0.4, -0.2, 0.5], [-0.6, 0.6, 0.8], [0.8, -1.5, 0.4], [1.2, 1.0, 0.3]])
OFFSETS_CM = (2, 5, 10, 14, 20, 27, 40)


def main() -> None:
    torch.set_num_threads(2)
    mics = avgeom.load_rig("av16.3").mics.positions.numpy()
    gccs = [avgeom.gcc_phat(torch.from_numpy(source_frames(p, mics, n_frames=4, snr_db=20, seed=3 + i)).double(),
                            max_lag=48, upsample=4) for i, p in enumerate(SOURCES)]
    rng = np.random.default_rng(0)
    print("| start off the source | ends within 5 mm | median final error (mm) |")
    print("|---|---|---|")
    for off in OFFSETS_CM:
        errors = []
        for p0, gcc in zip(SOURCES, gccs):
            for _ in range(4):
                u = rng.standard_normal(3)
                start = p0 + off / 100 * u / np.linalg.norm(u)
                errors.append(np.linalg.norm(avgeom.refine(gcc, start, mics, 64000.0).numpy() - p0))
        e = np.array(errors)
        print(f"| {off} cm | {np.mean(e < 0.005) * 100:.0f} % of {len(e)} | {np.median(e) * 1e3:.1f} |")


if __name__ == "__main__":
    main()
