"""GCF over an outside grid: building `avgeom.PointGrid` for a 5 cm lattice of the AV16.3 source box
(72 x 184 x 32 = 423,936 points, 120 pairs) and evaluating it, beside the code of an earlier commit (run
from a temporary git worktree, in a fresh process, like ours, alternated with ours) and pyroomacoustics'
SRP-PHAT on the same points and signals. Prints a Markdown table with the load average; memory is the
peak resident set of the process above what it held before building.

    .venv/bin/python -m benchmarks.bench_grid [--baseline REV] [--repeat N] [--pra-points N]

pyroomacoustics evaluates its steered response point by point in Python, so it runs on the first N
points of the same lattice (default 2,000) and its time is scaled to the whole grid (stated as such).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from benchmarks._baseline import BASELINE, checkout_of, load_average, run_snippet

STEP = 0.05

CHILD = r"""
import json, resource, sys, time
import torch
torch.set_num_threads(2)
import avgeom
rig = avgeom.load_rig("av16.3")
box = getattr(rig, "source_box", None) or rig.room
try:
    from avgeom import AcousticSetup, GCFOperator
except ImportError:
    from avgeom.maps import AcousticSetup
    from avgeom.gcf import GCFOperator
from avgeom.framing import Framing
import numpy as np
setup = AcousticSetup.from_rig(rig)
points = avgeom.room_grid(*box, STEP)
x = np.random.default_rng(0).standard_normal((16, 320 * 16))
gcc = setup.gcc(Framing.from_seconds(16000).frames(torch.from_numpy(x))[:15])
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
if hasattr(avgeom, "PointGrid"):
    grid = avgeom.PointGrid(points, setup)
    op = grid.operator
else:
    op = GCFOperator(setup.lag_index(points), setup.width, setup.mask(points))
build = time.perf_counter() - t0
t0 = time.perf_counter()
values = op(gcc)
evaluate = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"build_s": build, "evaluate_s": evaluate, "memory_gb": (peak - before) / 1e6,
                  "nnz": op.nnz, "points": int(points[..., 0].numel()), "checksum": float(values.sum())}))
""".replace("STEP", repr(STEP))


def run_child(checkout: Path | None = None) -> dict:
    """Build and evaluate in a fresh process: the installed avgeom, or that of `checkout`."""
    return run_snippet(CHILD, checkout)


def pyroomacoustics_seconds(n_points: int) -> tuple[float, int]:
    """Seconds pyroomacoustics' SRP-PHAT (near field, its own steering vectors) takes on the first
    `n_points` points of the lattice, for the same mics and the same 15 frames of the same samples."""
    import pyroomacoustics as pra
    from pyroomacoustics.doa.doa import ModeVector

    import avgeom

    rig = avgeom.load_rig("av16.3")
    mics = rig.mics.positions.numpy()
    points = avgeom.room_grid(*rig.source_box, STEP).reshape(-1, 3).numpy()[:n_points]
    x = np.random.default_rng(0).standard_normal((16, 320 * 16))
    nfft = 640
    X = np.array([pra.transform.stft.analysis(s, nfft, 320).T for s in x])  # (M, F, 15)
    srp = pra.doa.algorithms["SRP"](mics.T, 16000, nfft, c=340.0, num_src=1, dim=3)
    grid = SimpleNamespace(n_points=len(points), x=points[:, 0], y=points[:, 1], z=points[:, 2], values=None)
    grid.set_values = lambda v: setattr(grid, "values", v)
    srp.grid = grid  # the same points: pyroomacoustics' grid replaced by the lattice's
    srp.mode_vec = ModeVector(mics.T, 16000, nfft, 340.0, grid, mode="near")
    srp.freq_bins = np.arange(1, nfft // 2)  # every bin but DC and Nyquist, as GCC-PHAT uses
    srp.num_freq, srp.num_snap, srp.num_pairs = len(srp.freq_bins), X.shape[2], 120  # set by locate_sources
    t0 = time.perf_counter()
    srp._process(X)
    return time.perf_counter() - t0, len(points)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default=BASELINE, help=f"git revision of the baseline (default {BASELINE})")
    ap.add_argument("--repeat", type=int, default=3, help="fresh processes for each side, alternated (default 3)")
    ap.add_argument("--pra-points", type=int, default=2000)
    args = ap.parse_args()
    loads = [load_average()]
    ours, base = [], []
    with checkout_of(args.baseline) as tree:
        for _ in range(args.repeat):
            ours.append(run_child())
            base.append(run_child(tree))
    loads.append(load_average())
    pra_s, n = pyroomacoustics_seconds(args.pra_points)
    points = ours[0]["points"]
    pra_full = pra_s / n * points

    def stats(runs: list[dict], key: str) -> tuple[float, float]:
        values = sorted(r[key] for r in runs)
        return values[0], values[len(values) // 2]

    print(f"5 cm lattice of the AV16.3 source box: {points:,} points, 120 pairs; GCF of 15 frames; "
          f"{args.repeat} fresh processes per row, alternated; load average {loads[0]} before, {loads[1]} after")
    print("| | build, best (s) | build, median (s) | memory (GB) | look-ups | evaluate 15 frames, best (s) |")
    print("|---|---|---|---|---|---|")
    for name, runs in (("avgeom", ours), (f"baseline {args.baseline}", base)):
        (b_min, b_med), (e_min, _), (m_min, _) = (stats(runs, k) for k in ("build_s", "evaluate_s", "memory_gb"))
        print(f"| {name} | {b_min:.2f} | {b_med:.2f} | {m_min:.2f} | {runs[0]['nnz']:,} | {e_min:.2f} |")
    print(f"| pyroomacoustics SRP-PHAT | - | - | - | - | {pra_full:.0f} (scaled from {n:,} points: {pra_s:.2f} s) |")
    best, base_best = stats(ours, "build_s")[0], stats(base, "build_s")[0]
    print(f"\nbuild: baseline / avgeom = {base_best / best:.2f}x (best), "
          f"{stats(base, 'build_s')[1] / stats(ours, 'build_s')[1]:.2f}x (median); memory "
          f"{stats(base, 'memory_gb')[0] / max(stats(ours, 'memory_gb')[0], 1e-9):.1f}x less; "
          f"pyroomacoustics / avgeom (build + evaluate, best) = "
          f"{pra_full / (best + stats(ours, 'evaluate_s')[0]):.0f}x; same GCF: "
          f"{all(abs(b['checksum'] - o['checksum']) <= 1e-6 * abs(b['checksum']) for o, b in zip(ours, base))}")


if __name__ == "__main__":
    main()
