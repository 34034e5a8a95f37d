"""Continuous depth from the audio: the GCF along a camera ray, and a local 3D refinement of a GCF peak.

The paper's 3D output back-projects the image estimate at D_kmax, one of 9 fixed depth planes 0.2-0.35 m
apart, so its depth is quantised to the plane spacing. Here the depth is searched along the camera ray
through the estimate instead (`ray_depth`):

1. the GCC of the chosen audio frames (the stGCF / vgGCF window) is pooled into one frame (`pooled_gcc`;
   the GCF is linear in the GCC, so this is the mean of the frames' GCFs) and each pair's GCC resampled
   8 times finer once (`PooledGCF`), so that the 1-sample lag grid does not quantise the depth;
2. the ray's segment inside the source box is sampled every `step` metres of depth (default 2 cm),
   optionally shifted by an `offset` (the mouth below a tracked face-box centre, `MOUTH_OFFSET_M`);
3. the best sample is refined on a `refine_step` grid (1 mm) within one step on either side with the
   exact fractional GCF (`avgeom.gcf_fractional`), and a parabola through the best three values gives
   the final depth.

The confidence of a depth is the peak's contrast along the ray: (peak - median) / (1.4826 MAD), the
peak's height in robust standard deviations of the ray's GCF (0 when the maximum is at an end of the
searched segment). Speech gives tens, silence a few; a caller falls back to its smoothed track below a
threshold, and weighs a weak peak less (`stnet.kalman.KalmanNoise.audio_sigma`).

`refine_peak` searches the pooled GCF in 3D near a start point (lattices, coarse then fine, inside the
source box). `DepthTrack` turns one speaker's image track on one camera into a smoothed 3D track: per
frame the ray search, then, when confident, the 3D peak next to the ray, fused with the camera ray by a
constant-velocity Kalman filter (`stnet.kalman`).
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import numpy as np
import torch

from avgeom import AcousticSetup, Camera, gcf_fractional
from avgeom.tdoa import path_differences

from .kalman import TRAINED, ConstantVelocityKalman, KalmanNoise, ray_measurement

Box3 = tuple[Any, Any]
"""(lo (3,), hi (3,)) world metres: the box of valid source positions."""

RAY_STEP = 0.02
"""Depth step of the ray search, metres."""

REFINE_STEP = 0.001
"""Depth step of the refinement around the best ray sample, metres."""

MOUTH_OFFSET_M = -0.07
"""World z of the mouth (where a talker's sound comes from) relative to the face-box centre, metres:
the mean over the training split's seated-talker scene, -0.063 to -0.072 m on its three cameras."""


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


class PooledGCF:
    """The GCF of one pooled GCC frame (1, P, width) (`pooled_gcc`) at any world points.

    `__call__` reads each pair's GCC resampled `upsample` times finer (Catmull-Rom, once per frame) at the
    nearest lag: one look-up per point and pair, lag error at most 1 / (2 upsample) sample (1.3 mm of
    path difference at 16 kHz and the default 8), for searches over many points. `exact` reads the GCC
    itself at the exact delays (`avgeom.gcf_fractional`, Catmull-Rom, differentiable).
    """

    def __init__(self, gcc: torch.Tensor, setup: AcousticSetup, upsample: int = 8) -> None:
        setup.check_gcc(gcc)
        if gcc.shape[0] != 1:
            raise ValueError(f"gcc: expected one pooled frame (1, P, width), got {tuple(gcc.shape)}; see pooled_gcc")
        self.gcc, self.setup, self.upsample = gcc.to(torch.float64), setup, upsample
        width = gcc.shape[-1]
        self.table = self.gcc[0] @ _resampler(width, upsample)  # (P, L)
        self._offset = torch.arange(gcc.shape[1]) * self.table.shape[1]
        self._centre = torch.full((gcc.shape[1],), (width - 1) / 2, dtype=torch.float64)

    def lags(self, points: torch.Tensor) -> torch.Tensor:
        """GCC lag-axis positions (..., P), fractional samples, of world points (..., 3): the TDOA in
        samples (`avgeom.tdoa.path_differences` on the setup's checked pairs, no re-validation per call)
        plus the centre lag."""
        s = self.setup
        return path_differences(torch.as_tensor(points, dtype=torch.float64), s.mic_positions, s.pairs,
                                s.lag_rate / s.c, self._centre)

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """GCF (...) at world points (..., 3), from the resampled table."""
        idx = (self.lags(points) * self.upsample).round().clamp(0, self.table.shape[1] - 1).to(torch.int64)
        return self.table.reshape(-1)[idx + self._offset].mean(-1)

    def exact(self, points: torch.Tensor) -> torch.Tensor:
        """GCF (...) at world points (..., 3) at their exact delays (cubic interpolation of the GCC)."""
        return gcf_fractional(self.gcc, self.lags(points))[0]


def ray_depth_range(camera: Camera, uv: Any, box: Box3, offset: Any = None) -> tuple[float, float] | None:
    """Camera-frame depths (near, far) m where the ray through pixel `uv` (2,), shifted by the world
    `offset` (3,) m (see `ray_depth`), is inside `box`; None when it misses it (or the lens cannot
    image `uv`)."""
    return _segment(*camera_ray(camera, uv, offset), box)


def _segment(origin: torch.Tensor, direction: torch.Tensor, box: Box3) -> tuple[float, float] | None:
    """Depths (near, far) where origin + d direction is inside `box`, or None."""
    if not bool(torch.isfinite(direction).all()):
        return None
    lo, hi = (torch.as_tensor(b, dtype=torch.float64).reshape(3) for b in box)
    near, far = 1e-6, float("inf")
    for a in range(3):  # slab method: X(d) = origin + d direction
        if abs(float(direction[a])) < 1e-12:
            if not lo[a] < origin[a] < hi[a]:
                return None
            continue
        d0, d1 = sorted(((float(lo[a]) - float(origin[a])) / float(direction[a]),
                         (float(hi[a]) - float(origin[a])) / float(direction[a])))
        near, far = max(near, d0), min(far, d1)
    return (near, far) if far > near else None


def ray_depth(field: PooledGCF, camera: Camera, uv: Any, box: Box3, offset: Any = None,
              step: float = RAY_STEP, refine_step: float = REFINE_STEP) -> RayDepth:
    """The depth along the camera ray through pixel `uv` (2,) where the pooled GCF `field` is highest,
    searched every `step` m of depth inside `box`, then refined on `refine_step` with the exact GCF.

    `offset` (3,) world metres, default none: the sound comes from that far off the tracked point (a
    tracked face-box centre is about 7 cm above the mouth), so the candidates are backproject(uv, d) +
    offset, and `RayDepth.point` is the source (the mouth), `depth` the tracked point's depth."""
    if not (0 < refine_step <= step):
        raise ValueError(f"step, refine_step: expected 0 < refine_step <= step metres, got {step}, {refine_step}")
    return _search(field, *camera_ray(camera, uv, offset), box, step, refine_step)


def _search(field: PooledGCF, centre: torch.Tensor, direction: torch.Tensor, box: Box3, step: float,
            refine_step: float) -> RayDepth:
    """`ray_depth` along the line centre + d direction (world metres, d the camera depth)."""
    span = _segment(centre, direction, box)
    if span is None:
        return _no_depth()
    near, far = span
    n = max(2, int((far - near) / step) + 1)
    depths = near + (far - near) * torch.arange(n, dtype=torch.float64) / (n - 1)
    values = field(centre + depths[:, None] * direction)
    best = int(values.argmax())
    median = values.median()
    spread = 1.4826 * (values - median).abs().median()
    inside = 0 < best < n - 1  # a maximum on the searched segment's end is no peak
    confidence = float((values[best] - median) / spread) if inside and float(spread) > 0 else 0.0
    h = float(depths[1] - depths[0])
    m = max(1, round(h / refine_step))
    fine = depths[best] + h * torch.arange(-m, m + 1, dtype=torch.float64) / m
    fine = fine[(fine >= near) & (fine <= far)]
    fine_values = field.exact(centre + fine[:, None] * direction)
    depth, value = _parabola_peak(fine, fine_values)
    return RayDepth(depth, centre + depth * direction, value, confidence)


class DepthTrack:
    """One speaker's 3D track on one camera from its image positions and the audio.

    `update(gcc, uv, t)` with the pooled GCC (1, P, width) of the frame's audio window, the tracked image
    position (2,) px and the frame time t s. The ray search (`ray_depth`) is trusted when its confidence
    reaches ``noise.min_confidence``; then the GCF peak next to the ray (`refine_peak`, within 8 cm) is the
    audio's 3D measurement, of error ``noise.audio_sigma(confidence)``. A weak one (below
    ``noise.full_confidence``) neither starts the track nor is used where it is improbable under the track
    (squared Mahalanobis distance above ``noise.audio_gate``); "trusted" is whether it was used. The Kalman
    filter (`stnet.kalman`) takes the ray across its direction (unless `ray_measures` is False: audio only, uv
    then being the audio's own peak pixel) and the audio point when trusted. `offset` (3,) m: the sound source
    relative to the tracked point (see `ray_depth`). Returns the filtered source position (3,) m, the frame's
    `RayDepth` and whether the audio was trusted.
    """

    def __init__(self, camera: Camera, setup: AcousticSetup, box: Box3, offset: Any = None,
                 noise: KalmanNoise = TRAINED, step: float = RAY_STEP, ray_measures: bool = True) -> None:
        self.camera, self.setup, self.box, self.offset, self.step = camera, setup, box, offset, step
        self.ray_measures = ray_measures
        self.filter = ConstantVelocityKalman(noise)
        self.focal_px = float(camera.K[1, 1])
        self.time: float | None = None
        self.heard = False  # whether any audio was trusted yet

    def update(self, gcc: torch.Tensor, uv: Any, t: float) -> tuple[np.ndarray, RayDepth, bool]:
        kf, noise = self.filter, self.filter.noise
        if self.time is not None:
            kf.predict(max(0.0, t - self.time))
        self.time = t
        field = PooledGCF(gcc, self.setup)
        line = camera_ray(self.camera, uv, self.offset)  # one back-projection (lens undistortion) per frame
        found = _search(field, *line, self.box, self.step, REFINE_STEP)
        trusted = bool(found.confidence >= noise.min_confidence and np.isfinite(found.depth))
        weak = found.confidence < noise.full_confidence
        origin, direction = (v.numpy() for v in line)
        if self.ray_measures and self.heard and _distance_to_line(kf.position, origin, direction) > noise.restart_m:
            self.heard = False  # the image track jumped away from the 3D track: start again on the new ray
        usable = trusted and (self.heard or not weak)  # a weak peak never starts the track
        audio = refine_peak(field, found.point, self.box)[0].numpy() if usable else None
        if not self.heard:  # no audio used yet: (re)start on the ray, at a confident audio point if any
            if audio is not None:
                kf.start(audio, np.eye(3) * noise.sigma_audio**2)
                self.heard = True
                return kf.position, found, True
            depth = found.depth if found.confidence > 0 else self._box_depth()
            _, H, R = ray_measurement(origin, direction, depth, self.focal_px, noise.sigma_px)
            along = direction / np.linalg.norm(direction)
            kf.start(origin + depth * direction, H.T @ R @ H + np.outer(along, along))  # 1 m along the ray
            return kf.position, found, False
        if self.ray_measures:
            kf.update(*ray_measurement(origin, direction, self._predicted_depth(origin), self.focal_px, noise.sigma_px))
        if audio is not None:
            R = np.eye(3) * noise.audio_sigma(found.confidence) ** 2
            if weak and kf.distance2(audio, np.eye(3), R) > noise.audio_gate:  # a weak peak far from the track
                trusted = False
            else:
                kf.update(audio, np.eye(3), R)
        kf.confine(*(np.asarray(b, dtype=float) for b in self.box))
        return kf.position, found, trusted

    def _predicted_depth(self, origin: np.ndarray) -> float:
        """Camera depth of the filter's point, taken back to the tracked point (minus the offset)."""
        shift = origin - self.camera.center.numpy()
        return max(float(self.camera.depth(torch.from_numpy(self.filter.position - shift))), 0.1)

    def _box_depth(self) -> float:
        """Camera depth of the source box's centre (where a ray that misses the box starts)."""
        lo, hi = (torch.as_tensor(b, dtype=torch.float64) for b in self.box)
        return max(float(self.camera.depth((lo + hi) / 2)), 0.1)


def refine_peak(field: PooledGCF, start: Any, box: Box3, radius: float = 0.08,
                steps: tuple[float, ...] = (0.02, 0.005, 0.0015)) -> tuple[torch.Tensor, float]:
    """The point (3,) near world `start` (3,) m where the pooled GCF `field` is highest, and its value.

    A cubic lattice of spacing steps[0] within `radius` m of the start, then lattices of each finer step
    spanning one previous step on either side of the best point so far, all clipped to `box`."""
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
        values = field(points)
        i = int(values.argmax())
        if float(values[i]) > value:
            best, value = points[i], float(values[i])
        half = s
    return best, value


def _distance_to_line(point: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> float:
    """Distance (m) of `point` (3,) from the line origin + d direction."""
    u = direction / np.linalg.norm(direction)
    v = point - origin
    return float(np.linalg.norm(v - (v @ u) * u))


@functools.lru_cache(maxsize=8)
def _resampler(width: int, upsample: int) -> torch.Tensor:
    """(width, L) matrix taking a GCC row to its values every 1 / upsample lag (L = (width - 1) upsample
    + 1) with the Catmull-Rom kernel of `avgeom.gcf_fractional`: row i is lag i's basis function."""
    positions = torch.arange((width - 1) * upsample + 1, dtype=torch.float64) / upsample
    basis = torch.eye(width, dtype=torch.float64)[:, None, :]  # each lag alone, as a frame of one pair
    return gcf_fractional(basis, positions[:, None])


def camera_ray(camera: Camera, uv: Any, offset: Any = None) -> tuple[torch.Tensor, torch.Tensor]:
    """The ray through pixel uv as origin (3,) (the optical centre + `offset`) and world displacement (3,)
    per metre of camera depth: point(d) = origin + d direction."""
    uv_t = torch.as_tensor(uv, dtype=torch.float64).reshape(2)
    centre = camera.center.to(torch.float64)
    direction = camera.backproject(uv_t, torch.tensor(1.0, dtype=torch.float64)) - centre
    if offset is not None:
        centre = centre + torch.as_tensor(offset, dtype=torch.float64).reshape(3)
    return centre, direction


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
