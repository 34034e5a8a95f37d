"""Camera benchmark: back-projection of the paper's full-image grid at 9 depths, projection of 1e5
points, each beside OpenCV on the same points. Prints a Markdown table (median of repeated runs).

    .venv/bin/python -m benchmarks.bench_camera
"""

from __future__ import annotations

import cv2
import numpy as np
import torch

import avgeom
from benchmarks._timing import run_times


def median_ms(fn, repeat: int = 50, warmup: int = 5) -> float:
    return 1e3 * float(np.median(run_times(fn, repeat, warmup)))


def main() -> None:
    torch.set_num_threads(2)
    cam = avgeom.load_rig("av16.3").cameras["cam1"]
    K, dist, E = cam.K.numpy(), cam.dist.numpy(), cam.extrinsic.numpy()
    depths = torch.tensor([1.5 + 0.35 * k for k in range(9)], dtype=torch.float64)
    grid = avgeom.image_grid(cam.width, cam.height)  # (96, 120, 2)
    g = np.random.default_rng(0)
    uv = np.stack([g.uniform(0, 359, 100_000), g.uniform(0, 287, 100_000)], axis=-1)
    X = cam.backproject(uv, g.uniform(0.5, 6.0, len(uv)))
    Xc = X @ E[:, :3].T + E[:, 3]  # OpenCV gets camera-frame points (AV16.3's M is a scaled rotation)
    grid_np = grid.reshape(-1, 2).numpy()

    def cv2_backproject():
        rays = cv2.undistortPoints(grid_np[:, None], K, dist)[:, 0]
        rays = np.concatenate([rays, np.ones((len(rays), 1))], axis=1)
        return np.linalg.solve(E[:, :3], (depths.numpy()[:, None, None] * rays - E[:, 3]).reshape(-1, 3).T)

    rows = []
    for dtype in (torch.float32, torch.float64):
        gd, dd = grid.to(dtype), depths.to(dtype)
        Xt = torch.as_tensor(X, dtype=dtype)
        rows.append((f"backproject 120x96 grid x 9 depths ({str(dtype)[6:]})",
                     median_ms(lambda gd=gd, dd=dd: cam.depth_planes(gd, dd)), median_ms(cv2_backproject), 2.0))
        rows.append((f"project 1e5 points ({str(dtype)[6:]})", median_ms(lambda Xt=Xt: cam.project(Xt), repeat=20),
                     median_ms(lambda: cv2.projectPoints(Xc, np.zeros(3), np.zeros(3), K, dist), repeat=20), 5.0))
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, OpenCV {cv2.__version__}\n")
    print("| operation | avgeom (ms) | OpenCV (ms) | OpenCV / avgeom | target (ms) | met |")
    print("|---|---|---|---|---|---|")
    for name, ours, ref, target in rows:
        met = "yes" if ours <= target else "no"
        print(f"| {name} | {ours:.2f} | {ref:.2f} | {ref / ours:.1f}x | ≤ {target:g} | {met} |")
    print("\nOpenCV back-projection: cv2.undistortPoints (5 fixed-point iterations, not converged at the corners) "
          "and one solve per depth.")


if __name__ == "__main__":
    main()
