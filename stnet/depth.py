"""Continuous depth from the audio: the GCF along a camera ray, and a local 3D refinement of a GCF peak.

The paper's 3D output back-projects the image estimate at D_kmax, one of 9 fixed depth planes 0.2-0.35 m
apart, so its depth is quantised to the plane spacing. Here the depth is searched along the camera ray
through the estimate instead:

1. the GCC of the chosen audio frames (the stGCF / vgGCF window) is pooled into one frame (the GCF is
   linear in the GCC, so this is the mean of the frames' GCFs);
2. the ray's segment inside the source box is sampled every `step` metres of depth (default 2 cm), and
   the GCF is read at each point's exact delays (`avgeom.gcf_fractional`, cubic interpolation between
   lags, so the 1-sample lag grid does not quantise the depth);
3. the best sample is refined on a `refine_step` grid (1 mm) within one step on either side, and a
   parabola through the best three values gives the final depth.

The confidence of a depth is the peak's contrast along the ray: (peak - median) / (1.4826 MAD), the
peak's height in robust standard deviations of the ray's GCF. Speech gives tens, silence a few
(`RayDepth.confidence`); a caller falls back to its smoothed track below a threshold.

`DepthTrack` turns one speaker's image track on one camera into a smoothed 3D track: per frame the ray
depth, trusted above a confidence threshold, then a constant-velocity Kalman filter (`stnet.kalman`).

`refine_peak` does the same in 3D for audio-only localisation: from a start point (a stGCF peak on its
depth plane), a local lattice search of the pooled GCF, coarse then fine, inside the source box.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch

from avgeom import AcousticSetup, Camera, gcf_fractional, tdoa

from .kalman import TRAINED, ConstantVelocityKalman, KalmanNoise, ray_measurement

Box3 = tuple[Any, Any]
"""(lo (3,), hi (3,)) world metres: the box of valid source positions."""

RAY_STEP = 0.02
"""Depth step of the ray search, metres (the issue's bound: at most 2 cm)."""

REFINE_STEP = 0.001
"""Depth step of the refinement around the best ray sample, metres."""


class RayDepth(NamedTuple):
    """The audio depth along one camera ray: camera-frame `depth` m, world `point` (3,) m, the pooled GCF
    `value` there, and its `confidence` (peak contrast in robust standard deviations along the ray; 0
    when the ray misses the source box or no audio frame is given, with depth and point NaN)."""

    depth: float
    point: torch.Tensor
    value: float
    confidence: float


def pooled_gcc(gcc: Any, frames: Any = None, weights: Any = None) -> torch.Tensor:
    """The weighted mean (1, P, width) float64 of GCC frames (T, P, width) at indices `frames` (n,) of
    the first axis (default: all), with `weights` (n,) (default equal)."""
    g = torch.as_tensor(gcc).to(torch.float64)
    if g.ndim != 3:
        raise ValueError(f"gcc: expected shape (T, P, width), got {tuple(g.shape)}")
    idx = torch.arange(g.shape[0]) if frames is None else torch.as_tensor(frames, dtype=torch.int64).reshape(-1)
    w = torch.ones(idx.numel()) if weights is None else torch.as_tensor(weights)
    w = w.to(torch.float64).reshape(-1)
    if w.shape != idx.shape or not bool((w >= 0).all()) or float(w.sum()) <= 0:
        raise ValueError(f"weights: expected {idx.numel()} non-negative weights with a positive sum, got {w.tolist()}")
    return (g[idx] * w[:, None, None]).sum(0, keepdim=True) / w.sum()


def gcf_at_points(gcc: torch.Tensor, points: torch.Tensor, setup: AcousticSetup) -> torch.Tensor:
    """Fractional (cubic) GCF of pooled GCC (1, P, width) at world points (..., 3) -> (...)."""
    lags = tdoa(points, setup.mic_positions, setup.pairs, setup.c) * setup.lag_rate + (gcc.shape[-1] - 1) / 2
    return gcf_fractional(gcc, lags)[0]


def ray_depth_range(camera: Camera, uv: Any, box: Box3) -> tuple[float, float] | None:
    """Camera-frame depths (near, far) m where the ray through pixel `uv` (2,) is inside `box`, or None
    when it misses it (or the lens cannot image `uv`)."""
    centre, direction = _ray(camera, uv)
    if not bool(torch.isfinite(direction).all()):
        return None
    lo, hi = (torch.as_tensor(b, dtype=torch.float64).reshape(3) for b in box)
    near, far = 1e-6, float("inf")
    for a in range(3):  # slab method: X(d) = centre + d direction
        if abs(float(direction[a])) < 1e-12:
            if not lo[a] < centre[a] < hi[a]:
                return None
            continue
        d0, d1 = sorted(((float(lo[a]) - float(centre[a])) / float(direction[a]),
                         (float(hi[a]) - float(centre[a])) / float(direction[a])))
        near, far = max(near, d0), min(far, d1)
    return (near, far) if far > near else None


def ray_depth(gcc: torch.Tensor, camera: Camera, uv: Any, setup: AcousticSetup, box: Box3,
              step: float = RAY_STEP, refine_step: float = REFINE_STEP) -> RayDepth:
    """The depth along the camera ray through pixel `uv` (2,) where the pooled GCC (1, P, width) (see
    `pooled_gcc`) has its highest GCF, searched every `step` m of depth inside `box`, then refined."""
    if not (0 < refine_step <= step):
        raise ValueError(f"step, refine_step: expected 0 < refine_step <= step metres, got {step}, {refine_step}")
    span = ray_depth_range(camera, uv, box)
    if span is None:
        return _no_depth()
    near, far = span
    n = max(2, int((far - near) / step) + 1)
    depths = near + (far - near) * torch.arange(n, dtype=torch.float64) / (n - 1)
    centre, direction = _ray(camera, uv)
    values = gcf_at_points(gcc, centre + depths[:, None] * direction, setup)
    best = int(values.argmax())
    median = values.median()
    spread = 1.4826 * (values - median).abs().median()
    confidence = float((values[best] - median) / spread) if float(spread) > 0 else 0.0
    h = float(depths[1] - depths[0])
    m = max(1, round(h / refine_step))
    fine = depths[best] + h * torch.arange(-m, m + 1, dtype=torch.float64) / m
    fine = fine[(fine >= near) & (fine <= far)]
    fine_values = gcf_at_points(gcc, centre + fine[:, None] * direction, setup)
    depth, value = _parabola_peak(fine, fine_values)
    return RayDepth(depth, centre + depth * direction, value, confidence)


class DepthTrack:
    """One speaker's 3D track on one camera from its image positions and the audio.

    `update(gcc, uv, t)` with the pooled GCC (1, P, width) of the frame's audio window, the image position
    (2,) px and the frame time t s: the ray depth (`ray_depth`), trusted when its confidence reaches
    ``noise.min_confidence``; the Kalman filter takes the ray (across it: the pixel) and, if trusted, the
    depth (along it). Returns the filtered world point (3,) m and the `RayDepth` of the frame.
    """

    def __init__(self, camera: Camera, setup: AcousticSetup, box: Box3, noise: KalmanNoise = TRAINED,
                 step: float = RAY_STEP) -> None:
        self.camera, self.setup, self.box, self.step = camera, setup, box, step
        self.filter = ConstantVelocityKalman(noise)
        self.focal_px = float(camera.K[1, 1])
        self.time: float | None = None

    def update(self, gcc: torch.Tensor, uv: Any, t: float) -> tuple[np.ndarray, RayDepth]:
        kf, noise = self.filter, self.filter.noise
        if self.time is not None:
            kf.predict(max(0.0, t - self.time))
        self.time = t
        found = ray_depth(gcc, self.camera, uv, self.setup, self.box, self.step)
        centre, direction = (v.numpy() for v in _ray(self.camera, uv))
        trusted = found.confidence >= noise.min_confidence and np.isfinite(found.depth)
        if kf.x is None:
            depth = found.depth if np.isfinite(found.depth) else self._box_depth()
            _, H, R = ray_measurement(centre, direction, depth, self.focal_px, noise, with_depth=True)
            if not trusted:  # no depth to trust yet: start on the ray, 1 m either way along it
                R[2, 2] = max(R[2, 2], 1.0)
            kf.start(centre + depth * direction, H.T @ R @ H)  # H's rows are orthonormal
            return kf.position, found
        depth = found.depth if trusted else max(float(self.camera.depth(torch.from_numpy(kf.position))), 0.1)
        kf.update(*ray_measurement(centre, direction, depth, self.focal_px, noise, with_depth=trusted))
        return kf.position, found

    def _box_depth(self) -> float:
        """Camera depth of the source box's centre (where a ray that misses the box starts)."""
        lo, hi = (torch.as_tensor(b, dtype=torch.float64) for b in self.box)
        return max(float(self.camera.depth((lo + hi) / 2)), 0.1)


def refine_peak(gcc: torch.Tensor, start: Any, setup: AcousticSetup, box: Box3,
                radius: float = 0.15, steps: tuple[float, ...] = (0.025, 0.005)) -> tuple[torch.Tensor, float]:
    """The point (3,) near world `start` (3,) m with the highest pooled GCF (1, P, width), and its value.

    A cubic lattice of spacing steps[0] within `radius` m of the start, then lattices of each finer step
    spanning two of the previous step around the best point so far, all clipped to `box`."""
    lo, hi = (torch.as_tensor(b, dtype=torch.float64).reshape(3) for b in box)
    best = torch.as_tensor(start, dtype=torch.float64).reshape(3).clamp(lo, hi)
    half = radius
    value = float("-inf")
    for s in steps:
        k = max(1, round(half / s))
        axis = s * torch.arange(-k, k + 1, dtype=torch.float64)
        offsets = torch.stack(torch.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
        points = best + offsets
        points = points[((points > lo) & (points < hi)).all(-1)]
        if points.numel() == 0:
            break
        values = gcf_at_points(gcc, points, setup)
        i = int(values.argmax())
        if float(values[i]) > value:
            best, value = points[i], float(values[i])
        half = 2 * s
    return best, value


def _ray(camera: Camera, uv: Any) -> tuple[torch.Tensor, torch.Tensor]:
    """Optical centre (3,) and the world displacement (3,) per metre of depth along the ray through uv."""
    uv_t = torch.as_tensor(uv, dtype=torch.float64).reshape(2)
    centre = camera.center.to(torch.float64)
    return centre, camera.backproject(uv_t, torch.tensor(1.0, dtype=torch.float64)) - centre


def _parabola_peak(x: torch.Tensor, y: torch.Tensor) -> tuple[float, float]:
    """Vertex (x, y) of the parabola through the best sample of equally spaced (x, y) and its neighbours;
    the best sample itself at an edge or where the three are not concave."""
    i = int(y.argmax())
    if 0 < i < len(y) - 1:
        a, b, c = (float(v) for v in y[i - 1: i + 2])
        curvature = a - 2 * b + c
        if curvature < 0:
            shift = 0.5 * (a - c) / curvature
            h = float(x[1] - x[0])
            return float(x[i]) + shift * h, b - 0.25 * (a - c) * shift
    return float(x[i]), float(y[i])


def _no_depth() -> RayDepth:
    nan = float("nan")
    return RayDepth(nan, torch.full((3,), nan, dtype=torch.float64), nan, 0.0)
