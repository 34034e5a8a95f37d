"""A plain numpy implementation of the acoustic measurement, written the way the reference code does it:
pairwise GCC-PHAT, back-projection with 20 fixed-point undistortion steps, a Python-loop room mask,
delays and fancy-index look-ups recomputed for every video frame. The tests use it as an oracle and the
benchmark as its baseline.
"""

from __future__ import annotations

import numpy as np

ROOM = ((-1.8, -7.2, -0.04), (1.8, 2.0, 1.56))


def reference_gcc(sig: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """GCC-PHAT of two frames of N samples: lags -N ... N (index N = lag 0), no epsilon."""
    n = sig.size + ref.size
    R = np.fft.rfft(sig, n=n) * np.conj(np.fft.rfft(ref, n=n))
    cc = np.fft.irfft(R / np.abs(R), n=n)
    return np.concatenate((cc[-(n // 2):], cc[: n // 2 + 1]))


def plain_gcc_frames(frames: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(T, M, N) windowed frames -> (T, P, 2N + 1), one pair at a time."""
    return np.stack([np.stack([reference_gcc(f[i], f[j]) for i, j in pairs]) for f in frames])


def plain_backproject(camera, uv: np.ndarray, depths: np.ndarray) -> np.ndarray:
    """Pixels (Q, 2) at depths (D,) -> world points (D, Q, 3): normalise, remove skew, 20 fixed-point
    undistortion steps (Bouguet), lift to each depth, camera -> world."""
    K = camera.K.numpy()
    k1, k2, p1, p2, k3 = camera.dist.numpy()
    E = camera.extrinsic.numpy()
    y_d = (uv[:, 1] - K[1, 2]) / K[1, 1]
    x_d = (uv[:, 0] - K[0, 2] - K[0, 1] * y_d) / K[0, 0]
    x, y = x_d.copy(), y_d.copy()
    for _ in range(20):
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        x, y = (x_d - dx) / radial, (y_d - dy) / radial
    M_inv = np.linalg.inv(E[:, :3])
    out = []
    for z in depths:
        cam = np.stack([z * x, z * y, np.full_like(x, z)], axis=1)
        out.append((cam - E[:, 3]) @ M_inv.T)
    return np.stack(out)


def plain_mask(points: np.ndarray, room=ROOM) -> np.ndarray:
    """(D, Q, 3) -> (D, Q) bool, one point at a time."""
    (x0, y0, z0), (x1, y1, z1) = room
    mask = np.zeros(points.shape[:2], dtype=bool)
    for d in range(points.shape[0]):
        for q in range(points.shape[1]):
            x, y, z = points[d, q]
            mask[d, q] = x0 < x < x1 and y0 < y < y1 and z0 < z < z1
    return mask


def plain_lag_index(points: np.ndarray, mics: np.ndarray, pairs: np.ndarray, fs: float, max_lag: int,
                    c: float = 340.0) -> np.ndarray:
    """(..., 3) -> (..., P) GCC lag-axis indices rint(tau fs + max_lag)."""
    d = np.linalg.norm(points[..., None, :] - mics, axis=-1)
    return np.rint((d[..., pairs[:, 0]] - d[..., pairs[:, 1]]) / c * fs + max_lag).astype(np.int64)


def plain_maps(gcc: np.ndarray, lag_index: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """One frame's GCC (P, W), lag indices (D, Q, P), mask (D, Q) -> maps (D, Q) by fancy indexing."""
    pair = np.arange(gcc.shape[0])
    return gcc[pair, lag_index].mean(axis=-1) * mask


def plain_stgcf(history: np.ndarray, lag_index: np.ndarray, mask: np.ndarray, m2: int = 1,
                penalty: float = 0.0125) -> tuple[list[int], list[int], np.ndarray, int]:
    """The reference's frame selection over GCC frames (m1, P, W), oldest first: frames back t and depth
    indices k of the m2 best frames (descending), their penalised maps (m2, D, Q) and the best point."""
    m1 = history.shape[0]
    maps, scores = [], []
    for i in range(m1):  # i = frames back from the newest
        r = plain_maps(history[m1 - 1 - i], lag_index, mask) * (1 - penalty * i)
        maps.append(r)
        scores.append(r.max())
    order = [int(i) for i in np.argsort(-np.array(scores), kind="stable")[:m2]]
    ks = [int(np.unravel_index(np.argmax(maps[i]), maps[i].shape)[0]) for i in order]
    best = maps[order[0]]
    return order, ks, np.stack([maps[i] for i in order]), int(np.argmax(best[ks[0]]))


def plain_vggcf(history: np.ndarray, camera, face_uv: np.ndarray, search_uv: np.ndarray, depths: np.ndarray,
                mics: np.ndarray, pairs: np.ndarray, fs: float, max_lag: int, m2: int = 3,
                penalty: float = 0.0125, backproject=plain_backproject) -> tuple[list[int], list[int], np.ndarray]:
    """vgGCF over GCC frames (m1, P, W), oldest first: guidance on the face grid (Qf, 2), maps at the chosen
    (t, k) on the search grid (Qs, 2) -> t, k (descending score) and maps (m2, Qs)."""
    face = backproject(camera, face_uv, depths)
    t, k, _, _ = plain_stgcf(history, plain_lag_index(face, mics, pairs, fs, max_lag), plain_mask(face), m2, penalty)
    search = backproject(camera, search_uv, depths[k])
    lags = plain_lag_index(search, mics, pairs, fs, max_lag)
    mask = plain_mask(search)
    m1 = history.shape[0]
    maps = [plain_maps(history[m1 - 1 - ti], lags[i: i + 1], mask[i: i + 1])[0] * (1 - penalty * ti)
            for i, ti in enumerate(t)]
    return t, k, np.stack(maps)
