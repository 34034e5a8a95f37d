"""Sampling grids: the paper's 3 px grid over the image or over a box, and a 3D grid over a room box.

Pixel grids have shape (ny, nx, 2): [row = y, col = x], (u, v) last, float64 pixels (0-based). Flatten
with ``grid.reshape(-1, 2)`` for a point list in row-major (y, then x) order.
"""

from __future__ import annotations

import math
from typing import Any, overload

import numpy as np
import torch

from ._convert import NumpyLike, as_tensor, device_of, returns_input_kind


def image_grid(width: int, height: int, step: float = 3.0, device: torch.device | str | None = None) -> torch.Tensor:
    """Grid over the whole image, ends inclusive: u = linspace(0, W - 1, W // step), likewise v: (ny, nx, 2)
    float64 pixels, a torch tensor on `device` (default CPU).

    360x288 at 3 px gives the reference's 120x96 = 11,520 points (3.017 x 3.021 px apart):

    >>> g = image_grid(360, 288)
    >>> tuple(g.shape), g[0, 1].tolist()
    ((96, 120, 2), [3.0168067226890756, 0.0])
    """
    if width < 2 or height < 2 or step <= 0:
        raise ValueError(f"image_grid: expected width, height >= 2 and step > 0, got {width}, {height}, {step}")
    return _grid(0.0, 0.0, width - 1.0, height - 1.0, max(2, int(width // step)), max(2, int(height // step)), device)


def box_grid(x0: float, y0: float, w: float, h: float, step: float = 3.0,
             device: torch.device | str | None = None) -> torch.Tensor:
    """Grid over the box [x0, x0 + w] x [y0, y0 + h] (pixels), ends inclusive, floor(size / step) points
    per axis and at least 2 (a 120x120 box gives 40x40; boxes under 6 px still give a 2x2 grid):
    (ny, nx, 2) float64, a torch tensor on `device` (default CPU)."""
    if not (w > 0 and h > 0 and step > 0 and math.isfinite(x0 + y0 + w + h)):
        raise ValueError(f"box_grid: expected a finite box with w, h > 0 and step > 0, got {(x0, y0, w, h)}")
    return _grid(x0, y0, x0 + w, y0 + h, max(2, math.floor(w / step)), max(2, math.floor(h / step)), device)


def _grid(u0: float, v0: float, u1: float, v1: float, nx: int, ny: int,
          device: torch.device | str | None) -> torch.Tensor:
    u = torch.linspace(u0, u1, nx, dtype=torch.float64, device=device)
    v = torch.linspace(v0, v1, ny, dtype=torch.float64, device=device)
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    return torch.stack([uu, vv], dim=-1)


@overload
def room_grid(lo: torch.Tensor, hi: Any, step: float = ...) -> torch.Tensor: ...

@overload
def room_grid(lo: Any, hi: torch.Tensor, step: float = ...) -> torch.Tensor: ...

@overload
def room_grid(lo: NumpyLike, hi: NumpyLike, step: float = ...) -> np.ndarray: ...


@returns_input_kind
def room_grid(lo: Any, hi: Any, step: float = 0.1) -> Any:
    """Cell centres of a `step`-metre lattice filling the box [lo, hi] (world metres, (3,) each):
    (nx, ny, nz, 3) float64, [x, y, z] last, ceil(size / step) cells per axis centred in the box, so every
    point is strictly inside it (the room mask keeps them all)."""
    lo_t, hi_t = (as_tensor(b, "lo, hi", torch.float64).reshape(-1) for b in (lo, hi))
    if lo_t.shape != (3,) or hi_t.shape != (3,) or not bool(torch.isfinite(lo_t).all() & torch.isfinite(hi_t).all()):
        raise ValueError(f"room_grid: expected finite lo and hi of 3 coordinates each, got {lo!r}, {hi!r}")
    if not (step > 0 and bool((hi_t > lo_t).all())):
        raise ValueError(f"room_grid: expected hi > lo on every axis and step > 0, got {lo!r}, {hi!r}, {step!r}")
    axes = []
    for a, b in zip(lo_t.tolist(), hi_t.tolist()):
        n = max(1, math.ceil((b - a) / step - 1e-9))  # (n - 1) step < b - a: a margin on both sides
        axes.append(a + (b - a - (n - 1) * step) / 2 + step * torch.arange(n, dtype=torch.float64, device=lo_t.device))
    return torch.stack(torch.meshgrid(*axes, indexing="ij"), dim=-1)


@overload
def room_mask(points: torch.Tensor, box: tuple[Any, Any]) -> torch.Tensor: ...

@overload
def room_mask(points: Any, box: tuple[torch.Tensor, Any] | tuple[Any, torch.Tensor]) -> torch.Tensor: ...

@overload
def room_mask(points: NumpyLike, box: tuple[NumpyLike, NumpyLike]) -> np.ndarray: ...


@returns_input_kind
def room_mask(points: Any, box: tuple[Any, Any]) -> Any:
    """True for points (..., 3) strictly inside the box (lo (3,), hi (3,)) metres."""
    p = as_tensor(points, "points", device=device_of(points, box))
    lo, hi = (as_tensor(b, "box", p.dtype, p.device) for b in box)
    return ((p > lo) & (p < hi)).all(dim=-1)


def depth_list(base: float, step: float, count: int = 9) -> torch.Tensor:
    """Depths base + step k, k = 0 ... count - 1: (count,) float64 metres."""
    if not (base > 0 and step > 0 and count >= 1):
        raise ValueError(f"base, step, count: expected > 0, > 0, >= 1, got {base}, {step}, {count}")
    return base + step * torch.arange(count, dtype=torch.float64)
