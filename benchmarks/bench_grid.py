"""GCF over an outside grid: building `avgeom.PointGrid` for a 5 cm lattice of the AV16.3 source box
(72 x 184 x 32 = 423,936 points, 120 pairs) and evaluating it, beside the code of an earlier commit (run
from a temporary git worktree, in a fresh process, like ours) and pyroomacoustics' SRP-PHAT on the same
points and signals. Prints a Markdown table; memory is the peak resident set of the process above what it
held before building.

    .venv/bin/python -m benchmarks.bench_grid [--baseline REV] [--pra-points N]

pyroomacoustics evaluates its steered response point by point in Python, so it runs on the first N
points of the same lattice (default 2,000) and its time is scaled to the whole grid (stated as such).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

REPO = Path(__file__).resolve().parents[1]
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


BYPASS_EDITABLE = (
    "import sys\n"  # import the baseline's avgeom from PYTHONPATH, not the editable install's finder
    "sys.meta_path[:] = [f for f in sys.meta_path if '__editable__' not in getattr(f, '__module__', '')]\n")


def run_child(checkout: Path | None = None) -> dict:
    """Build and evaluate in a fresh process: the installed avgeom, or that of `checkout`."""
    env, code = dict(os.environ), CHILD
    if checkout is not None:
        env["PYTHONPATH"] = str(checkout)
        code = BYPASS_EDITABLE + CHILD + f"assert avgeom.__file__.startswith({str(checkout)!r})\n"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=checkout or REPO)
    if out.returncode != 0:
        raise RuntimeError(f"benchmark process for {checkout or 'this checkout'} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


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
    ap.add_argument("--baseline", default="1591f67", help="git revision of the baseline (default: before issue 11)")
    ap.add_argument("--pra-points", type=int, default=2000)
    args = ap.parse_args()
    ours = run_child()
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "baseline"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(tree), args.baseline],
                       check=True, capture_output=True)
        if not (tree / "avgeom" / "calib").exists():  # installed as avgeom.calib; a plain checkout has calib/
            (tree / "avgeom" / "calib").symlink_to(tree / "calib", target_is_directory=True)
        try:
            base = run_child(tree)
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], check=True)
    pra_s, n = pyroomacoustics_seconds(args.pra_points)
    pra_full = pra_s / n * ours["points"]
    print(f"5 cm lattice of the AV16.3 source box: {ours['points']:,} points, 120 pairs; GCF of 15 frames")
    print("| | build (s) | memory (GB) | look-ups | evaluate 15 frames (s) |")
    print("|---|---|---|---|---|")
    print(f"| avgeom | {ours['build_s']:.2f} | {ours['memory_gb']:.2f} | {ours['nnz']:,} | {ours['evaluate_s']:.2f} |")
    print(f"| baseline {args.baseline} | {base['build_s']:.2f} | {base['memory_gb']:.2f} | {base['nnz']:,} | "
          f"{base['evaluate_s']:.2f} |")
    print(f"| pyroomacoustics SRP-PHAT | - | - | - | {pra_full:.0f} (scaled from {n:,} points: {pra_s:.2f} s) |")
    print(f"\nbuild: baseline / avgeom = {base['build_s'] / ours['build_s']:.1f}x; memory "
          f"{base['memory_gb'] / max(ours['memory_gb'], 1e-9):.1f}x less; pyroomacoustics / avgeom "
          f"(build + evaluate) = {pra_full / (ours['build_s'] + ours['evaluate_s']):.0f}x; same GCF: "
          f"{abs(base['checksum'] - ours['checksum']) <= 1e-6 * abs(base['checksum'])}")


if __name__ == "__main__":
    main()
