"""Acoustic measurement: ours against a plain numpy implementation written the way the reference does it.

Same run, same inputs (the AV16.3 rig, cam1, seq24's depths, 16 mics / 120 pairs, a simulated white-noise
source at 20 dB SNR). Prints a markdown table; times are the median (and best) of repeated runs on this
machine's CPU threads.

    python -m benchmarks.bench_acoustics [--frames N] [--plain-frames N] [--threads N] [--baseline REV]
        [--rounds N] [--vggcf-only]

The last table times vgGCF beside the code of an earlier commit (a temporary git worktree), each in fresh
processes, alternated.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from statistics import median

import numpy as np
import torch

import avgeom
from avgeom import (
    AcousticSetup,
    Framing,
    GCCStream,
    GCFOperator,
    MapGrid,
    StGCFStream,
    box_grid,
    gcc_phat,
    image_grid,
    vggcf,
)
from avgeom.roomsim import simulate
from benchmarks._baseline import BASELINE, checkout_of, load_average, run_snippet
from benchmarks._timing import run_times
from tests._reference import (
    plain_backproject,
    plain_gcc_frames,
    plain_lag_index,
    plain_mask,
    plain_stgcf,
    plain_vggcf,
)

FACE = (190.0, 105.0, 25.0, 30.0)
SEARCH = (142.0, 60.0, 120.0, 120.0)


def timed(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """(median, best) seconds of `repeat` calls after one warm-up call."""
    times = run_times(fn, repeat)
    return median(times), min(times)


def audio(rig, seconds: float) -> np.ndarray:
    cam = rig.cameras["cam1"]
    source = cam.backproject(np.array([200.0, 120.0]), np.float64(2.55))
    noise = np.random.default_rng(0).standard_normal(int(seconds * rig.fs))
    return simulate(noise, source, rig.mics.positions.numpy(), rig.fs, snr_db=20, seed=0)


def plain_stgcf_frame(history: list[np.ndarray], cam, uv: np.ndarray, depths: np.ndarray, mics: np.ndarray,
                      pairs: np.ndarray) -> tuple[list[int], list[int], int]:
    """One video frame of the reference's full-frame stGCF: everything recomputed, 1281-lag GCC."""
    points = plain_backproject(cam, uv, depths)
    mask = plain_mask(points)
    lags = plain_lag_index(points, mics, pairs, 16000, 640)
    t, k, _, best = plain_stgcf(np.stack(history), lags, mask, m2=1)
    return t, k, best


VGGCF_CHILD = r"""
import json
import torch
if THREADS:
    torch.set_num_threads(THREADS)
import avgeom
from avgeom import AcousticSetup, Framing, vggcf
from avgeom.roomsim import simulate
from benchmarks._timing import run_times
import numpy as np
rig = avgeom.load_rig("av16.3")
cam, depths, setup = rig.cameras["cam1"], rig.depths("seq24", "cam1"), AcousticSetup.from_rig(rig)
source = cam.backproject(np.array([200.0, 120.0]), np.float64(2.55))
x = simulate(np.random.default_rng(0).standard_normal(16000), source, rig.mics.positions.numpy(), rig.fs, snr_db=20,
             seed=0)
window = setup.gcc(Framing.from_seconds(rig.fs).frames(torch.from_numpy(x))[-15:].float())
times = run_times(lambda: vggcf(window, cam, setup, depths, FACE, SEARCH), 100, 5)
print(json.dumps({"median_ms": 1e3 * float(np.median(times)), "best_ms": 1e3 * min(times)}))
""".replace("FACE", repr(FACE)).replace("SEARCH", repr(SEARCH))


def vggcf_beside_baseline(revision: str, rounds: int, threads: int | None) -> None:
    """vgGCF of one tracker frame, this checkout and `revision` in fresh processes, alternated."""
    child = VGGCF_CHILD.replace("THREADS", str(threads or 0))
    loads = [load_average()]
    ours, base = [], []
    with checkout_of(revision) as tree:
        for _ in range(rounds):
            ours.append(run_snippet(child))
            base.append(run_snippet(child, tree))
    loads.append(load_average())
    print(f"\nvgGCF beside the baseline ({rounds} fresh processes each, alternated, 100 calls each; load average "
          f"{loads[0]} before, {loads[1]} after):\n")
    print("| vgGCF, one tracker frame | median of medians (ms) | best (ms) |")
    print("|---|---|---|")
    for name, runs in (("avgeom", ours), (f"baseline {revision}", base)):
        print(f"| {name} | {median(r['median_ms'] for r in runs):.2f} | {min(r['best_ms'] for r in runs):.2f} |")
    ratio = median(r["median_ms"] for r in base) / median(r["median_ms"] for r in ours)
    print(f"\nbaseline / avgeom = {ratio:.2f}x (medians); target ≤ 3 ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="video frames streamed through ours")
    parser.add_argument("--plain-frames", type=int, default=3, help="video frames through the plain version")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    parser.add_argument("--baseline", default=BASELINE, help=f"git revision of the vgGCF baseline ({BASELINE})")
    parser.add_argument("--rounds", type=int, default=3, help="fresh processes per side for the vgGCF baseline")
    parser.add_argument("--vggcf-only", action="store_true", help="only the vgGCF table beside the baseline")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.vggcf_only:
        vggcf_beside_baseline(args.baseline, args.rounds, args.threads)
        return

    rig = avgeom.load_rig("av16.3")
    cam = rig.cameras["cam1"]
    depths = rig.depths("seq24", "cam1")
    setup = AcousticSetup.from_rig(rig)
    mics, pairs = setup.mic_positions.numpy(), setup.pairs.numpy()
    framing = Framing.from_seconds(rig.fs)
    first = 8  # the first video frame with 15 audio frames of history
    n_video = first + max(args.frames, args.plain_frames) + 1
    x = audio(rig, n_video * 0.04 + 0.1)
    rows: list[tuple[str, str, str, str]] = []

    # --- full-frame stGCF, streaming ------------------------------------------------------------------
    t0 = time.perf_counter()
    grid = MapGrid(cam, image_grid(cam.width, cam.height), depths, setup)
    build = time.perf_counter() - t0
    stream = GCCStream(setup)
    st = StGCFStream(stream, grid)
    ours_peaks = {}
    stream.push(torch.from_numpy(x[:, : 640 * first]))
    ours_peaks[first] = st.at_video_frame(first, rig.fps)  # the first window: 15 maps at once
    per_frame = []
    for fr in range(first + 1, first + 1 + args.frames):
        t = time.perf_counter()
        stream.push(torch.from_numpy(x[:, 640 * (fr - 1): 640 * fr]))
        ours_peaks[fr] = st.at_video_frame(fr, rig.fps)
        per_frame.append(time.perf_counter() - t)
    ours_stgcf = median(per_frame)

    plain_times, agree = [], 0
    uv = image_grid(cam.width, cam.height).reshape(-1, 2).numpy()
    frames_all = framing.frames(torch.from_numpy(x)).numpy().astype(np.float64)
    history = list(plain_gcc_frames(frames_all[2 * first - 16: 2 * first - 2], pairs))
    for fr in range(first + 1, first + 1 + args.plain_frames):
        t = time.perf_counter()
        history = history[2:] + list(plain_gcc_frames(frames_all[2 * fr - 3: 2 * fr - 1], pairs))
        tt, kk, best = plain_stgcf_frame(history, cam, uv, depths.numpy(), mics, pairs)
        plain_times.append(time.perf_counter() - t)
        ours = ours_peaks[fr]
        agree += tt == ours.t.tolist() and kk == ours.k.tolist() and np.allclose(uv[best], ours.peak_uv.numpy())
    plain_stgcf_s = median(plain_times)
    rows.append(("full-frame stGCF, one video frame (120x96 grid, 9 depths, 120 pairs, 15 frames), streaming",
                 f"{plain_stgcf_s * 1e3:.0f} ms", f"{ours_stgcf * 1e3:.2f} ms ({1 / ours_stgcf:.0f} frames/s)",
                 f"{plain_stgcf_s / ours_stgcf:.0f}x"))

    # --- GCF kernels: one audio frame's full-frame maps -------------------------------------------------
    g1 = stream.window(stream.count - 1, 1)
    table = setup.lag_index(grid.points)
    flat = (table + torch.arange(120) * setup.width).reshape(-1, 120)
    rows_op = GCFOperator(table, setup.width, grid.mask, encoding="rows")
    g_np, lag_np, mask_np = g1[0].numpy(), table.reshape(9, -1, 120).numpy(), grid.mask.reshape(9, -1).numpy()
    kernels = {
        "sparse matrix of lag changes (ours)": lambda: grid(g1),
        "sparse matrix, one row per point": lambda: rows_op(g1),
        "flat batched gather (torch)": lambda: g1.reshape(1, -1)[:, flat].mean(-1),
        "fancy-index gather (numpy, reference)": lambda: g_np[np.arange(120), lag_np].mean(-1) * mask_np,
    }
    kernel_times = {name: timed(fn, 5 if "numpy" in name or "torch" in name else 30) for name, fn in kernels.items()}

    # --- vgGCF, one tracker, one video frame ------------------------------------------------------------
    window = stream.window(stream.count - 1, 15)
    ours_vg = timed(lambda: vggcf(window, cam, setup, depths, FACE, SEARCH), 100)
    face_uv, search_uv = box_grid(*FACE).reshape(-1, 2).numpy(), box_grid(*SEARCH).reshape(-1, 2).numpy()
    plain_window = plain_gcc_frames(frames_all[stream.count - 15: stream.count], pairs)
    plain_vg = timed(lambda: plain_vggcf(plain_window, cam, face_uv, search_uv, depths.numpy(), mics, pairs,
                                         16000, 640), 5)
    rows.append(("vgGCF, one tracker, one video frame (25x30 face, 120x120 search -> 3x40x40)",
                 f"{plain_vg[0] * 1e3:.1f} ms", f"{ours_vg[0] * 1e3:.2f} ms", f"{plain_vg[0] / ours_vg[0]:.0f}x"))

    # --- GCC-PHAT, 16 mics, one audio frame -------------------------------------------------------------
    one = torch.from_numpy(frames_all[:1].astype(np.float32))
    ours_gcc = timed(lambda: gcc_phat(one, setup.pairs, setup.max_lag), 300)
    plain_gcc = timed(lambda: plain_gcc_frames(frames_all[:1], pairs), 20)
    rows.append(("GCC-PHAT, 16 mics (120 pairs), one audio frame", f"{plain_gcc[0] * 1e3:.2f} ms",
                 f"{ours_gcc[0] * 1e3:.3f} ms", f"{plain_gcc[0] / ours_gcc[0]:.0f}x"))

    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; grid build (once per camera and depth "
          f"set): {build:.2f} s; GCF look-ups per audio frame: {grid.operator.nnz:,} instead of "
          f"{table.numel():,}")
    print(f"plain and ours agree on (t, k, peak pixel) in {agree} of {args.plain_frames} video frames\n")
    print("| measurement | plain numpy (reference style) | ours | ratio |")
    print("|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print("\n| one audio frame's full-frame GCF (103,680 points x 120 pairs) | median | best |")
    print("|---|---|---|")
    for name, (med, best) in kernel_times.items():
        print(f"| {name} | {med * 1e3:.2f} ms | {best * 1e3:.2f} ms |")
    print(f"\nbest of runs: stGCF frame {min(per_frame) * 1e3:.2f} ms, vgGCF {ours_vg[1] * 1e3:.2f} ms, "
          f"GCC-PHAT {ours_gcc[1] * 1e3:.3f} ms")
    vggcf_beside_baseline(args.baseline, args.rounds, args.threads)


if __name__ == "__main__":
    main()
