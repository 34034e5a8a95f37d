"""Ray casting against the scene's primitives: ellipsoids (people), oriented boxes and the room box.

A ray is X(s) = o + s d. With the renderer's rays (d = a pixel's back-projection at camera depth 1),
s is the camera-frame depth of the hit, so depths from any primitive compare directly.
"""

from __future__ import annotations

import numpy as np


def ray_ellipsoid(origin: np.ndarray, dirs: np.ndarray, center: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Ray parameter s (...) of the first hit of rays o + s d (`origin` (3,), `dirs` (..., 3)) with
    ellipsoids {c + A u : |u| <= 1} (`center` (..., 3), `axes` (..., 3, 3), broadcast against the rays);
    inf where a ray misses or meets it only behind the origin."""
    W = np.linalg.inv(axes)
    o = np.einsum("...ij,...j->...i", W, origin - center)
    d = np.einsum("...ij,...j->...i", W, dirs)
    return _nearest_root(np.einsum("...i,...i->...", d, d), np.einsum("...i,...i->...", d, o),
                         np.einsum("...i,...i->...", o, o) - 1)


def ellipsoid_hits(origin: np.ndarray, dirs: np.ndarray, center: np.ndarray,
                   inverse: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Many rays (`dirs` (..., 3)) against one ellipsoid given by its inverse W = A^-1 (3, 3): the ray
    parameters s (...) as `ray_ellipsoid`, and the rays in its unit-sphere frame, o' (3,) and d' (..., 3),
    so that a hit's sphere coordinates are u = o' + s d'."""
    o = (inverse @ (origin - center)).astype(dirs.dtype)
    d = dirs @ inverse.T.astype(dirs.dtype)
    return _nearest_root(np.einsum("...i,...i->...", d, d), d @ o, o @ o - 1), o, d


def _nearest_root(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Smallest positive root s of a s^2 + 2 b s + c = 0 (a > 0) when real, else inf."""
    disc = b * b - a * c
    s = (-b - np.sqrt(np.maximum(disc, 0))) / a
    return np.where((disc > 0) & (s > 0), s, np.inf).astype(np.result_type(a, b))


def ray_box(origin: np.ndarray, dirs: np.ndarray, center: np.ndarray, rotation: np.ndarray,
            half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First hit of rays with an oriented box (slab method): s (...) (inf on a miss) and the index
    (...) int of the face hit, 2 * axis + (1 if on the box's + side else 0)."""
    o = rotation.T @ (origin - center)
    d = dirs.astype(np.float64) @ rotation
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1, t2 = (-half - o) * inv, (half - o) * inv
    near, far = np.minimum(t1, t2), np.maximum(t1, t2)
    near = np.where(np.isnan(near), -np.inf, near)
    far = np.where(np.isnan(far), np.inf, far)
    axis = np.argmax(near, axis=-1)
    s_near, s_far = near.max(-1), far.min(-1)
    hit = (s_near <= s_far) & (s_near > 0)
    plus = np.take_along_axis(d, axis[..., None], -1)[..., 0] < 0
    return np.where(hit, s_near, np.inf), 2 * axis + plus


def ray_room(origin: np.ndarray, dirs: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where rays from inside the box [lo, hi] leave it: s (...) and the face index (...) int,
    2 * axis + (1 for the hi wall, 0 for the lo wall)."""
    d = dirs.astype(np.float64)
    with np.errstate(divide="ignore"):
        s_axis = np.where(d > 0, (hi - origin) / d, np.where(d < 0, (lo - origin) / d, np.inf))
    axis = np.argmin(s_axis, axis=-1)
    s = np.take_along_axis(s_axis, axis[..., None], -1)[..., 0]
    hi_side = np.take_along_axis(d, axis[..., None], -1)[..., 0] > 0
    return s, 2 * axis + hi_side


def bounding_points(center: np.ndarray, extent: np.ndarray) -> np.ndarray:
    """27 points (..., 27, 3) of the axis-aligned box `center` ± `extent` (..., 3): corners, edge
    midpoints, face centres and centre. Their image bounds the box's image (distortion bends edges, so
    corners alone would not)."""
    grid = np.stack(np.meshgrid(*[np.array([-1.0, 0.0, 1.0])] * 3, indexing="ij"), -1).reshape(27, 3)
    return center[..., None, :] + grid * extent[..., None, :]


def silhouette(origin: np.ndarray, center: np.ndarray, axes: np.ndarray, n: int) -> np.ndarray:
    """`n` points (..., n, 3) on the contour of ellipsoids (`center` (..., 3), `axes` (..., 3, 3)) seen
    from `origin` (3,): where the rays from the origin graze them. Their projection outlines the
    ellipsoid's image. NaN for an ellipsoid that contains the origin.

    In unit-sphere coordinates the origin is o' = W (origin - c), W = A^-1, and the contour is the
    circle of the unit sphere in the plane u . o' = 1: centre o' / |o'|^2, radius sqrt(1 - 1 / |o'|^2).
    """
    o = np.einsum("...ij,...j->...i", np.linalg.inv(axes), origin - center)
    r2 = np.einsum("...i,...i->...", o, o)
    with np.errstate(invalid="ignore"):
        radius = np.sqrt(1 - 1 / r2)
    e1 = np.cross(o, np.where(np.abs(o[..., 2:]) < 0.9 * np.sqrt(r2)[..., None], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]))
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(o, e1) / np.sqrt(r2)[..., None]
    theta = 2 * np.pi * np.arange(n) / n
    ring = np.cos(theta)[:, None] * e1[..., None, :] + np.sin(theta)[:, None] * e2[..., None, :]
    u = (o / r2[..., None])[..., None, :] + radius[..., None, None] * ring
    return center[..., None, :] + np.einsum("...ij,...kj->...ki", axes, u)


def box_extent(rotation: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Half sizes (3,) of the axis-aligned box around an oriented box."""
    return np.abs(rotation) @ half


def pixel_rects(uv: np.ndarray, width: int, height: int, pad: float = 2.0,
                grow: float = 0.0) -> dict[int, tuple[slice, slice]]:
    """Image rectangles holding each of K sets of projected points `uv` (K, N, 2): {k: (rows, columns)}
    as slices, grown by `pad` pixels plus `grow` times the half size on each side. A set is left out
    when its rectangle misses the image or none of its points has a projection (all NaN: behind the
    camera or beyond its field of view); it gets the whole image when only some do."""
    finite = np.isfinite(uv).all(-1)
    some, every = finite.any(-1), finite.all(-1)
    lo = np.where(some[:, None], np.where(finite[..., None], uv, np.inf).min(axis=1), 0.0)
    hi = np.where(some[:, None], np.where(finite[..., None], uv, -np.inf).max(axis=1), 0.0)
    margin = pad + grow * (hi - lo) / 2
    start = np.maximum(np.floor(lo - margin), 0).astype(int)
    stop = np.minimum(np.ceil(hi + margin) + 1, [width, height]).astype(int)
    rects = {}
    for k in np.flatnonzero(some):
        if not every[k]:
            rects[int(k)] = (slice(0, height), slice(0, width))
        elif (start[k] < stop[k]).all():
            rects[int(k)] = (slice(start[k, 1], stop[k, 1]), slice(start[k, 0], stop[k, 0]))
    return rects
