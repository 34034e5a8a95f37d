"""Camera benchmark: back-projection of the paper's full-image grid at 9 depths, projection of 1e5
points, each beside the code of an earlier commit (a temporary git worktree) and OpenCV on the same
points. Prints a Markdown table with the load average: avgeom and the baseline run in fresh processes,
alternated, each reporting the median of its repeated calls; the table gives the median and the best of
those medians over the rounds.

    .venv/bin/python -m benchmarks.bench_camera [--baseline REV] [--rounds N] [--threads N]
"""

from __future__ import annotations

import argparse
from statistics import median

import cv2
import numpy as np
import torch

import avgeom
from benchmarks._baseline import BASELINE, checkout_of, load_average, run_snippet
from benchmarks._timing import run_times

CHILD = r"""
import json
import numpy as np
import torch
torch.set_num_threads(THREADS)
import avgeom
from benchmarks._timing import run_times
cam = avgeom.load_rig("av16.3").cameras["cam1"]
depths = torch.tensor([1.5 + 0.35 * k for k in range(9)], dtype=torch.float64)
grid = avgeom.image_grid(cam.width, cam.height)
g = np.random.default_rng(0)
uv = np.stack([g.uniform(0, 359, 100_000), g.uniform(0, 287, 100_000)], axis=-1)
X = cam.backproject(uv, g.uniform(0.5, 6.0, len(uv)))
out = {}
for dtype in (torch.float32, torch.float64):
    name = str(dtype)[6:]
    gd, dd, Xt = grid.to(dtype), depths.to(dtype), torch.as_tensor(X, dtype=dtype)
    out["backproject " + name] = 1e3 * float(np.median(run_times(lambda: cam.depth_planes(gd, dd), 50, 5)))
    out["project " + name] = 1e3 * float(np.median(run_times(lambda: cam.project(Xt), 20, 5)))
print(json.dumps(out))
"""

TARGETS = {"backproject": 2.0, "project": 5.0}


def median_ms(fn, repeat: int = 50, warmup: int = 5) -> float:
    return 1e3 * float(np.median(run_times(fn, repeat, warmup)))


def opencv_ms() -> dict[str, float]:
    """OpenCV on the same points: undistortPoints and one solve per depth; projectPoints."""
    cam = avgeom.load_rig("av16.3").cameras["cam1"]
    K, dist, E = cam.K.numpy(), cam.dist.numpy(), cam.extrinsic.numpy()
    depths = np.array([1.5 + 0.35 * k for k in range(9)])
    grid_np = avgeom.image_grid(cam.width, cam.height).reshape(-1, 2).numpy()
    g = np.random.default_rng(0)
    uv = np.stack([g.uniform(0, 359, 100_000), g.uniform(0, 287, 100_000)], axis=-1)
    X = cam.backproject(uv, g.uniform(0.5, 6.0, len(uv)))
    Xc = X @ E[:, :3].T + E[:, 3]  # OpenCV gets camera-frame points (AV16.3's M is a scaled rotation)

    def backproject():
        rays = cv2.undistortPoints(grid_np[:, None], K, dist)[:, 0]
        rays = np.concatenate([rays, np.ones((len(rays), 1))], axis=1)
        return np.linalg.solve(E[:, :3], (depths[:, None, None] * rays - E[:, 3]).reshape(-1, 3).T)

    return {"backproject": median_ms(backproject),
            "project": median_ms(lambda: cv2.projectPoints(Xc, np.zeros(3), np.zeros(3), K, dist), repeat=20)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default=BASELINE, help=f"git revision of the baseline (default {BASELINE})")
    ap.add_argument("--rounds", type=int, default=3, help="fresh processes for each side, alternated (default 3)")
    ap.add_argument("--threads", type=int, default=2, help="torch threads (default 2; 1 is steadier on a busy machine)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    child = CHILD.replace("THREADS", str(args.threads))
    loads = [load_average()]
    ours, base = [], []
    with checkout_of(args.baseline) as tree:
        for _ in range(args.rounds):
            ours.append(run_snippet(child))
            base.append(run_snippet(child, tree))
    reference = opencv_ms()
    loads.append(load_average())
    print(f"torch {torch.__version__}, {args.threads} threads, OpenCV {cv2.__version__}; {args.rounds} rounds; "
          f"load average {loads[0]} before, {loads[1]} after\n")
    print("| operation | avgeom (ms): median, best | baseline (ms): median, best | baseline / avgeom | OpenCV (ms) "
          "| OpenCV / avgeom | target (ms) | met |")
    print("|---|---|---|---|---|---|---|---|")
    for key in ours[0]:
        kind, dtype = key.split()
        a, b = [r[key] for r in ours], [r[key] for r in base]
        target, ref = TARGETS[kind], reference[kind]
        label = {"backproject": "backproject 120x96 grid x 9 depths", "project": "project 1e5 points"}[kind]
        print(f"| {label} ({dtype}) | {median(a):.2f}, {min(a):.2f} | {median(b):.2f}, {min(b):.2f} | "
              f"{median(b) / median(a):.2f}x | {ref:.2f} | {ref / median(a):.1f}x | ≤ {target:g} | "
              f"{'yes' if median(a) <= target else 'no'} |")
    print("\nOpenCV back-projection: cv2.undistortPoints (5 fixed-point iterations, not converged at the corners) "
          "and one solve per depth.")


if __name__ == "__main__":
    main()
