"""Pinhole camera with Brown-Conrady (OpenCV) / Caltech-Bouguet lens distortion.

The model, for a world point X (metres):

    [xc, yc, zc] = M @ X + t                 world -> camera frame (`extrinsic` = [M | t], 3x4)
    x = (xc / zc, yc / zc)                   normalised image plane, zc = the depth
    xd = distort(x; k1, k2, p1, p2, k3)      OpenCV's Brown-Conrady model (= Bouguet's, k3 = kc(5))
    (u, v, 1) = K @ (xd, 1)                  K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]], s = alpha_c * fx

Pixels are 0-based: (u, v) = (column, row) and the centre of the top-left pixel is (0, 0). `M` need not
be orthonormal: for AV16.3 it is K^-1 Pmat A^-1, which carries the alignment's similarity scale, so
"depth" stays the projective depth of the corpus's calibration frame as the reference code defines it.

Distortion calls kornia's `distort_points` on normalised coordinates (identity K, flattened points, so
its batching trap cannot occur); the skew, which kornia ignores, is applied here. Undistortion uses
Newton's method with the analytic Jacobian: on a 2 px grid of each AV16.3 image, corners included, it
reaches <= 1e-13 px (the float64 floor) in 5 steps, where the fixed-point iteration of Bouguet and kornia
(`undistort_points`) still leaves 1.2e-4 px after 20 iterations in cam2's corners (measured in
tests/test_camera.py::test_newton_undistortion_against_kornia_fixed_point).
"""

from __future__ import annotations

import functools
import math
from typing import Any, overload

import numpy as np
import torch
from kornia.geometry.calibration import distort_points

from ._convert import NumpyLike, as_tensor, device_of, returns_input_kind

UNDISTORT_MAX_STEPS = 12
"""Most Newton steps of the undistortion; it stops earlier once no residual exceeds the tolerance."""


class Camera:
    """A calibrated camera: intrinsics `K` (3, 3), distortion `dist` (5,), extrinsic [M | t] (3, 4).

    A camera is immutable once made. Parameters are float64 tensors; pass tensors with
    ``requires_grad=True`` to differentiate any result with respect to them. All methods take numpy
    arrays or torch tensors with any leading batch dimensions and return the same kind, in the input's
    floating dtype (float32 or float64).
    """

    def __init__(
        self,
        K: Any,
        dist: Any,
        extrinsic: Any,
        width: int,
        height: int,
        name: str = "",
    ) -> None:
        self.K = _checked_matrix(K, "K", (3, 3), torch.float64)
        self.dist = _padded_distortion(dist)
        self.extrinsic = _checked_matrix(extrinsic, "extrinsic", (3, 4), torch.float64)
        if not (isinstance(width, int) and isinstance(height, int) and width > 0 and height > 0):
            raise ValueError(f"width, height: expected positive integers, got {width!r}, {height!r}")
        if self.K[0, 0] <= 0 or self.K[1, 1] <= 0 or self.K[2].detach().tolist() != [0.0, 0.0, 1.0]:
            raise ValueError(f"K: expected fx > 0, fy > 0 and last row [0, 0, 1], got\n{self.K}")
        if abs(float(torch.linalg.det(self.extrinsic[:, :3].detach()))) < 1e-12:
            raise ValueError("extrinsic: the 3x3 part M of [M | t] is singular")
        self.width = width
        self.height = height
        self.name = name

    # --- constructors -------------------------------------------------------------------------------
    @classmethod
    def from_opencv(
        cls, K: Any, dist: Any, R: Any, T: Any, width: int, height: int, name: str = ""
    ) -> Camera:
        """OpenCV / CAV3D model: X_cam = R X + T, dist = (k1, k2, p1, p2[, k3]) in OpenCV order."""
        R = _checked_matrix(R, "R", (3, 3), torch.float64)
        T = as_tensor(T, "T", torch.float64).reshape(-1)
        if T.shape != (3,):
            raise ValueError(f"T: expected 3 values, got shape {tuple(T.shape)}")
        return cls(K, dist, torch.cat([R, T[:, None]], dim=1), width, height, name)

    @classmethod
    def from_pmat(
        cls,
        pmat: Any,
        K: Any,
        kc: Any,
        alpha_c: float,
        align: Any,
        width: int,
        height: int,
        name: str = "",
        one_based: bool = True,
    ) -> Camera:
        """AV16.3 / Bouguet model: Pmat = K [R t] (3, 4) in the calibration frame, `align` (4, 4) maps it
        to the world frame, kc = (k1, k2, p1, p2[, k5]), skew alpha_c.

        With ``one_based=True`` (the corpus's MATLAB convention) K's principal point is moved by -1 px so
        that the camera speaks 0-based pixels; the extrinsic K^-1 Pmat A^-1 is unchanged by that shift.
        """
        pmat = _checked_matrix(pmat, "Pmat", (3, 4), torch.float64)
        K = _checked_matrix(K, "K", (3, 3), torch.float64).clone()
        align = _checked_matrix(align, "align", (4, 4), torch.float64)
        if abs(float(torch.linalg.det(align))) < 1e-12:
            raise ValueError("align: the 4x4 alignment matrix is singular")
        extrinsic = torch.linalg.solve(K, pmat) @ torch.linalg.inv(align)
        K[0, 1] = float(alpha_c) * K[0, 0]
        if one_based:
            K[0, 2] -= 1.0
            K[1, 2] -= 1.0
        return cls(K, kc, extrinsic, width, height, name)

    # --- geometry -----------------------------------------------------------------------------------
    @property
    def center(self) -> torch.Tensor:
        """Optical centre in world coordinates, (3,) metres."""
        M, t = self.extrinsic[:, :3], self.extrinsic[:, 3]
        return -torch.linalg.solve(M, t)

    @functools.cached_property
    def valid_radius(self) -> float:
        """Largest normalised radius where the radial distortion r·(1 + k1 r² + k2 r⁴ + k3 r⁶) still
        increases; beyond it the model folds back and a far-off-axis point would land inside the image."""
        k1, k2, _, _, k3 = (float(v) for v in self.dist.detach())
        # d/dr [r (1 + k1 r^2 + k2 r^4 + k3 r^6)] = 1 + 3 k1 s + 5 k2 s^2 + 7 k3 s^3 with s = r^2
        roots = np.roots([c if abs(c) > 1e-12 else 0.0 for c in (7 * k3, 5 * k2, 3 * k1, 1.0)])
        positive = [r.real for r in roots if abs(r.imag) < 1e-12 and r.real > 0]
        return math.sqrt(min(positive)) if positive else math.inf

    @overload
    def depth(self, points: torch.Tensor) -> torch.Tensor: ...
    @overload
    def depth(self, points: NumpyLike) -> np.ndarray: ...

    @returns_input_kind
    def depth(self, points: Any) -> Any:
        """Camera-frame z of world points: (..., 3) -> (...), metres."""
        X = _points(points, "points", 3)
        E = self.extrinsic.to(X)
        return X @ E[2, :3] + E[2, 3]

    @overload
    def project(self, points: torch.Tensor) -> torch.Tensor: ...
    @overload
    def project(self, points: NumpyLike) -> np.ndarray: ...

    @returns_input_kind
    def project(self, points: Any) -> Any:
        """World points (..., 3) metres -> pixels (..., 2).

        NaN where the depth is ≤ 0 (behind the camera) or the point lies beyond `valid_radius`
        (outside the field of view where the distortion model folds back).
        """
        X = _points(points, "points", 3)
        K, dist, E = (p.to(X) for p in (self.K, self.dist, self.extrinsic))
        Xc = X @ E[:, :3].T + E[:, 3]
        z = Xc[..., 2:]
        in_front = z > 0
        x = Xc[..., :2] / torch.where(in_front, z, torch.ones_like(z))
        inside = in_front & (x.square().sum(-1, keepdim=True) < self.valid_radius**2)
        x = torch.where(inside, x, torch.zeros_like(x))
        xd = distort_points(x.reshape(-1, 2), _EYE.to(X), dist).reshape(x.shape)
        uv = xd @ K[:2, :2].T + K[:2, 2]
        return torch.where(inside, uv, torch.full_like(uv, math.nan))

    @overload
    def backproject(self, uv: torch.Tensor, depth: Any) -> torch.Tensor: ...
    @overload
    def backproject(self, uv: Any, depth: torch.Tensor) -> torch.Tensor: ...
    @overload
    def backproject(self, uv: NumpyLike, depth: NumpyLike) -> np.ndarray: ...

    @returns_input_kind
    def backproject(self, uv: Any, depth: Any) -> Any:
        """Pixels (..., 2) at camera-frame depths (...) metres -> world points (..., 3).

        `depth` broadcasts against the pixels' leading dimensions; it must be finite and > 0. Pixels the
        lens cannot image (outside the distortion's one-to-one region, never inside a real calibrated
        image) give NaN.
        """
        uv = _points(uv, "uv", 2, device_of(uv, depth))
        d = as_tensor(depth, "depth", uv.dtype, uv.device)
        try:
            shape = torch.broadcast_shapes(uv.shape[:-1], d.shape)
        except RuntimeError:
            raise ValueError(f"uv, depth: the depths {tuple(d.shape)} do not broadcast against the pixels' leading "
                             f"dimensions {tuple(uv.shape[:-1])} (uv has shape {tuple(uv.shape)})") from None
        if shape != uv.shape[:-1]:
            uv = uv.expand(*shape, 2)
        _require_positive_depth(d)
        rays = self._rays(uv)
        M_inv, b = self._camera_to_world(uv)
        return (d[..., None] * rays) @ M_inv.T + b

    @overload
    def depth_planes(self, uv: torch.Tensor, depths: Any) -> torch.Tensor: ...
    @overload
    def depth_planes(self, uv: Any, depths: torch.Tensor) -> torch.Tensor: ...
    @overload
    def depth_planes(self, uv: NumpyLike, depths: NumpyLike) -> np.ndarray: ...

    @returns_input_kind
    def depth_planes(self, uv: Any, depths: Any) -> Any:
        """Back-project pixels (..., 2) at each of D depths (D,) -> world points (D, ..., 3).

        The rays are undistorted once; each depth plane then costs one multiply-add per point.
        """
        uv = _points(uv, "uv", 2, device_of(uv, depths))
        d = as_tensor(depths, "depths", uv.dtype, uv.device)
        if d.ndim != 1:
            raise ValueError(f"depths: expected a 1-D list of depths, got shape {tuple(d.shape)}")
        _require_positive_depth(d)
        M_inv, b = self._camera_to_world(uv)
        directions = self._rays(uv) @ M_inv.T
        # b + d directions for every depth: one outer product (depths, 3 points) onto b repeated per point
        planes = torch.addmm(b.repeat(directions.numel() // 3)[None], d[:, None], directions.reshape(1, -1))
        return planes.reshape(d.shape[0], *directions.shape)

    @overload
    def is_visible(self, points: torch.Tensor) -> torch.Tensor: ...
    @overload
    def is_visible(self, points: NumpyLike) -> np.ndarray: ...

    @returns_input_kind
    def is_visible(self, points: Any) -> Any:
        """True for world points (..., 3) in front of the camera whose pixel lies inside the image,
        i.e. -0.5 ≤ u ≤ width - 0.5 and -0.5 ≤ v ≤ height - 0.5 (pixel edges)."""
        uv = self.project(as_tensor(points, "points"))
        u, v = uv[..., 0], uv[..., 1]
        return (u >= -0.5) & (u <= self.width - 0.5) & (v >= -0.5) & (v <= self.height - 0.5)

    # --- internals ----------------------------------------------------------------------------------
    def _rays(self, uv: torch.Tensor) -> torch.Tensor:
        """Pixels (..., 2) -> camera-frame rays (x, y, 1) (..., 3) with undistorted x, y."""
        K, dist = self.K.to(uv), self.dist.to(uv)
        y = (uv[..., 1] - K[1, 2]) / K[1, 1]
        x = (uv[..., 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
        if uv.numel():
            x, y = _undistort(x, y, dist)
        valid = torch.addcmul(x * x, y, y) < self.valid_radius**2  # NaN and inf fail it too
        xyz = (x, y, torch.ones_like(x))
        return torch.stack([torch.where(valid, c, math.nan) for c in xyz], dim=-1)

    def _camera_to_world(self, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(M^-1, -M^-1 t) in the dtype and on the device of `like`: X_world = M^-1 X_cam - M^-1 t."""
        E = self.extrinsic.to(like)
        M_inv = torch.linalg.inv(E[:, :3])
        return M_inv, -(M_inv @ E[:, 3])

    def __repr__(self) -> str:
        fx, fy, cx, cy = (float(self.K[i, j]) for i, j in ((0, 0), (1, 1), (0, 2), (1, 2)))
        return (
            f"Camera({self.name!r}, {self.width}x{self.height}, fx={fx:.2f}, fy={fy:.2f}, "
            f"cx={cx:.2f}, cy={cy:.2f}, dist={[round(float(v), 5) for v in self.dist]})"
        )


_EYE = torch.eye(3, dtype=torch.float64)


def undistort_normalized(
    xd: torch.Tensor, dist: torch.Tensor, max_steps: int = UNDISTORT_MAX_STEPS
) -> torch.Tensor:
    """Invert the Brown-Conrady distortion on normalised coordinates (..., 2) by Newton's method.

    Starts from x = xd / radial(xd) (one radial fixed-point step) and solves distort(x) = xd with the
    analytic 2x2 Jacobian until no residual |distort(x) - xd| exceeds 1e-14 (float64; 4e-7 in float32,
    just above its rounding floor); differentiable (autograd through the steps). `dist` = (k1, k2, p1,
    p2, k3). AV16.3's cameras converge to <= 1e-13 px in 5 steps (see the module docstring); on their
    3 px grids 4 steps reach the float64 floor and 3 the float32 one.
    """
    if xd.numel() == 0:
        return xd.clone()
    return torch.stack(_undistort(xd[..., 0], xd[..., 1], dist, max_steps), dim=-1)


def _undistort(u: torch.Tensor, v: torch.Tensor, dist: torch.Tensor,
               max_steps: int = UNDISTORT_MAX_STEPS) -> tuple[torch.Tensor, torch.Tensor]:
    """`undistort_normalized` of the coordinates u, v (...) -> x, y (...). Written as element-wise
    operations on whole tensors of one coordinate with 0-d coefficients, products and sums fused by
    `addcmul` (about 45 operations a step): for a few thousand pixels each operation costs its call, and
    this form is the cheapest per call in torch (broadcasts over a trailing axis of 2 cost several times
    more)."""
    k1, k2, p1, p2, k3 = dist.unbind()
    tol = 1e-14 if u.dtype == torch.float64 else 4e-7  # residual; 4e-7 is about 3 float32 steps at 1
    one = torch.ones((), dtype=u.dtype, device=u.device)
    twice_p1, twice_p2, six_p1, six_p2 = 2 * p1, 2 * p2, 6 * p1, 6 * p2
    g0, g1, g2 = 2 * k1, 4 * k2, 6 * k3  # 2 d(radial)/d(r2) = g0 + g1 r2 + g2 r2^2

    def radial(r2: torch.Tensor) -> torch.Tensor:  # 1 + k1 r2 + k2 r2^2 + k3 r2^3
        return torch.addcmul(one, r2, torch.addcmul(k1, r2, torch.addcmul(k2, r2, k3)))

    start = radial(torch.addcmul(u * u, v, v)).clamp(min=0.5)
    x, y = u / start, v / start
    for _ in range(max_steps):
        xx, yy, xy = x * x, y * y, x * y
        r2 = xx + yy
        rad = radial(r2)
        # residual distort(x) - xd, with distort = x radial + (2 p1 xy + p2 (r2 + 2 x^2), p1 (r2 + 2 y^2) + 2 p2 xy)
        fx = torch.addcmul(torch.addcmul(x * rad, xy, twice_p1), torch.add(r2, xx, alpha=2), p2) - u
        fy = torch.addcmul(torch.addcmul(y * rad, torch.add(r2, yy, alpha=2), p1), xy, twice_p2) - v
        if max(float(fx.detach().abs().max()), float(fy.detach().abs().max())) <= tol:
            break
        # its Jacobian [[a, b], [b, d]], g = 2 d(radial)/d(r2)
        g = torch.addcmul(g0, r2, torch.addcmul(g1, r2, g2))
        a = torch.addcmul(torch.addcmul(torch.addcmul(rad, g, xx), y, twice_p1), x, six_p2)
        d = torch.addcmul(torch.addcmul(torch.addcmul(rad, g, yy), y, six_p1), x, twice_p2)
        b = torch.addcmul(torch.addcmul(g * xy, x, twice_p1), y, twice_p2)
        inv_det = torch.reciprocal(torch.addcmul(a * d, b, b, value=-1))
        step_x = torch.addcmul(d * fx, b, fy, value=-1) * inv_det
        step_y = torch.addcmul(a * fy, b, fx, value=-1) * inv_det
        x, y = x - step_x, y - step_y
    return x, y


def _checked_matrix(x: Any, name: str, shape: tuple[int, int], dtype: torch.dtype) -> torch.Tensor:
    m = as_tensor(x, name, dtype)
    if tuple(m.shape) != shape:
        raise ValueError(f"{name}: expected a {shape[0]}x{shape[1]} matrix, got shape {tuple(m.shape)}")
    if not torch.isfinite(m).all():
        raise ValueError(f"{name}: contains NaN or infinite values")
    return m


def _padded_distortion(dist: Any) -> torch.Tensor:
    d = as_tensor(dist, "dist", torch.float64).reshape(-1)
    if d.numel() not in (4, 5):
        raise ValueError(f"dist: expected 4 or 5 coefficients (k1, k2, p1, p2[, k3]), got {d.numel()}")
    if not torch.isfinite(d).all():
        raise ValueError("dist: contains NaN or infinite values")
    return torch.cat([d, d.new_zeros(5 - d.numel())]) if d.numel() == 4 else d


def _points(x: Any, name: str, n: int, device: torch.device | None = None) -> torch.Tensor:
    t = as_tensor(x, name, device=device)
    if t.ndim == 0 or t.shape[-1] != n:
        raise ValueError(f"{name}: expected shape (..., {n}), got {tuple(t.shape)}")
    if t.numel() and not bool(t.abs().max() <= torch.finfo(t.dtype).max):  # max propagates NaN
        raise ValueError(f"{name}: contains NaN or infinite values")
    return t


def _require_positive_depth(d: torch.Tensor) -> None:
    if not (torch.isfinite(d).all() and (d > 0).all()):
        raise ValueError("depth: expected finite depths > 0 metres (camera-frame z)")
