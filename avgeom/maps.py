"""Acoustic maps on a camera: the GCF over an image grid at several depth planes, stGCF and vgGCF.

A map samples a pixel grid (ny, nx) at D camera-frame depths: the 3D points (D, ny, nx, 3) are the
back-projections of the grid, and points outside the source box are set to 0 (the reference's mask). The
GCF of one audio frame over them is a map (D, ny, nx), [depth, row = y, column = x].

Of the last m1 audio frames (t = 0 the newest, t = m1 - 1 the oldest), each (t, k) map is scored by its
peak times the time-lag penalty 1 - slope t (the reference's slope 0.0125; 0 turns it off). The m2 best
are kept, ordered by descending score, by one of two rules:

- ``"frames"`` (the reference code): the m2 best frames, each at the depth of its own peak;
- ``"maps"`` (the paper): the m2 best (t, k) maps, so one frame may give several depths.

`stgcf` evaluates that over a fixed grid (the whole image: 120 x 96 points), `vggcf` first over a face
box (guidance) and then, at the chosen (t, k) only, over a search box (a 120 x 120 crop gives 40 x 40
maps). The depth reported for 3D output, D_kmax, is that of the map holding the highest peak
(``"peak"``, the paper) or the most frequent chosen depth, ties to the smallest (``"mode"``, the code).

Geometry that does not move (a camera grid and its depths) is precomputed once in a `MapGrid`.
Streaming (one GCC and one map per audio frame, shared by every reader) is in `avgeom.stream`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Generic, overload

import numpy as np
import torch

from ._convert import Array, NumpyLike, as_tensor, device_of, returns_input_kind
from .acoustics import AcousticSetup
from .gcf import GCFOperator, gcc_columns, lookup_matrix
from .grids import box_grid

if TYPE_CHECKING:
    from .camera import Camera


@dataclass(frozen=True)
class Selection:
    """How maps are chosen: `m2` maps by `rule` ("frames" or "maps"), time-lag penalty 1 - `penalty` t,
    and D_kmax by `depth_rule` ("peak" or "mode")."""

    m2: int = 3
    rule: str = "frames"
    penalty: float = 0.0125
    depth_rule: str = "peak"

    def __post_init__(self) -> None:
        if not (isinstance(self.m2, int) and self.m2 >= 1):
            raise ValueError(f"m2: expected an integer >= 1, got {self.m2!r}")
        if self.rule not in ("frames", "maps"):
            raise ValueError(f"rule: expected 'frames' (reference) or 'maps' (paper), got {self.rule!r}")
        if self.depth_rule not in ("peak", "mode"):
            raise ValueError(f"depth_rule: expected 'peak' (paper) or 'mode' (reference), got {self.depth_rule!r}")
        if not (self.penalty >= 0 and math.isfinite(self.penalty)):
            raise ValueError(f"penalty: expected a slope >= 0, got {self.penalty!r}")

    def weights(self, m1: int, device: torch.device | None = None) -> torch.Tensor:
        """Penalty factors (m1,) float64 for t = 0 (newest) ... m1 - 1; they must stay positive."""
        w = 1 - self.penalty * torch.arange(m1, dtype=torch.float64, device=device)
        if w[-1] <= 0:
            raise ValueError(f"penalty: slope {self.penalty} makes frame {m1 - 1} weigh {float(w[-1]):g} <= 0")
        return w

    def choose(self, peaks: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """From penalised map peaks (m1, D), t = 0 first: the chosen t, k and scores (m2,), descending."""
        m1, n_depths = peaks.shape
        if self.rule == "frames":
            best, k = peaks.max(dim=1)
            scores, t = torch.sort(best, descending=True, stable=True)
            t, k, scores = t[: self.m2], k[t[: self.m2]], scores[: self.m2]
        else:
            scores, flat = torch.sort(peaks.reshape(-1), descending=True, stable=True)
            t, k, scores = flat[: self.m2] // n_depths, flat[: self.m2] % n_depths, scores[: self.m2]
        if t.numel() < self.m2:
            raise ValueError(f"m2: {self.m2} maps asked of {m1} frames x {n_depths} depths ({self.rule!r} rule)")
        return t, k, scores


STGCF = Selection(m2=1)
"""The reference stGCF: the best frame at its best depth."""
VGGCF = Selection(m2=3)
"""The reference vgGCF: the 3 best frames, each at its best depth."""


@dataclass(frozen=True)
class AcousticMaps(Generic[Array]):
    """Chosen maps (m2, ny, nx) float64 (penalised GCF, [row = y, col = x]) with their frame t (frames back
    from the newest), depth index k and penalised guidance score (m2,), descending; the pixel (u, v) (2,)
    of the highest peak, and D_kmax as a depth index and in metres. Arrays are numpy or torch
    (`AcousticMaps[np.ndarray]` or `AcousticMaps[torch.Tensor]`), as the function that made them was given."""

    maps: Array
    t: Array
    k: Array
    scores: Array
    peak_uv: Array
    depth_index: int
    depth: float


def _result(maps: torch.Tensor, uv: torch.Tensor, t: torch.Tensor, k: torch.Tensor, scores: torch.Tensor,
            depths: torch.Tensor, rule: str) -> AcousticMaps:
    best = int(maps.reshape(-1).argmax())
    i, rc = divmod(best, maps.shape[1] * maps.shape[2])
    peak_uv = uv.reshape(-1, 2)[rc]
    depth_index = int(k[i]) if rule == "peak" else int(torch.bincount(k).argmax())
    return AcousticMaps(maps, t, k, scores, peak_uv, depth_index, float(depths[depth_index]))


# --- fixed grids: stGCF ---------------------------------------------------------------------------------


class MapGrid:
    """A pixel grid (ny, nx, 2) of a camera at depths (D,), precomputed on the grid's device: 3D points
    (D, ny, nx, 3), source-box mask (D, ny, nx), lag table and its `GCFOperator` (torch tensors). Calling
    it on GCC frames (T, P, width) gives the maps (T, D, ny, nx), masked points 0, in the GCC's kind."""

    def __init__(self, camera: Camera, uv: Any, depths: Any, setup: AcousticSetup) -> None:
        device = device_of(uv, depths)
        self.uv = as_tensor(uv, "uv", torch.float64, device)
        if self.uv.ndim != 3 or self.uv.shape[-1] != 2:
            raise ValueError(f"uv: expected a pixel grid (ny, nx, 2), got {tuple(self.uv.shape)}")
        self.depths = as_tensor(depths, "depths", torch.float64, device)
        self.setup = setup
        self.points = camera.depth_planes(self.uv, self.depths)
        self.mask = setup.mask(self.points)
        self.operator = GCFOperator(setup.lag_index(self.points, dtype=torch.int16), setup.width, self.mask)

    @property
    def lag_rate(self) -> float:
        return self.setup.lag_rate

    @overload
    def __call__(self, gcc: torch.Tensor) -> torch.Tensor: ...
    @overload
    def __call__(self, gcc: NumpyLike) -> np.ndarray: ...

    @returns_input_kind
    def __call__(self, gcc: Any) -> Any:
        """Maps (T, D, ny, nx) of GCC frames (T, P, width), in the GCC's dtype, kind and device."""
        return self.operator(as_tensor(gcc, "gcc"))


@overload
def stgcf(gcc: torch.Tensor, grid: MapGrid, selection: Selection = ...) -> AcousticMaps[torch.Tensor]: ...

@overload
def stgcf(gcc: NumpyLike, grid: MapGrid, selection: Selection = ...) -> AcousticMaps[np.ndarray]: ...


@returns_input_kind
def stgcf(gcc: Any, grid: MapGrid, selection: Selection = STGCF) -> Any:
    """stGCF of the GCC of the last m1 audio frames (m1, P, width), oldest first, over a `MapGrid`.

    The `AcousticMaps` hold float64 maps (m2, ny, nx) in the GCC's kind, on its device."""
    g = as_tensor(gcc, "gcc")
    maps = grid.operator(g, torch.float64)  # (m1, D, ny, nx), oldest first
    w = selection.weights(g.shape[0], g.device).flip(0)
    penalised = maps * w[:, None, None, None]
    t, k, scores = selection.choose(penalised.flatten(-2).amax(-1).flip(0))
    chosen = penalised[g.shape[0] - 1 - t, k]
    return _result(chosen, grid.uv.to(g.device), t, k, scores, grid.depths, selection.depth_rule)


# --- moving boxes: vgGCF --------------------------------------------------------------------------------


@overload
def vggcf(gcc: torch.Tensor, camera: Camera, setup: AcousticSetup, depths: Any, face_box: Any, search_box: Any,
          selection: Selection = ..., step: float = ...) -> AcousticMaps[torch.Tensor]: ...

@overload
def vggcf(gcc: Any, camera: Camera, setup: AcousticSetup, depths: torch.Tensor, face_box: Any, search_box: Any,
          selection: Selection = ..., step: float = ...) -> AcousticMaps[torch.Tensor]: ...

@overload
def vggcf(gcc: NumpyLike, camera: Camera, setup: AcousticSetup, depths: NumpyLike, face_box: Any, search_box: Any,
          selection: Selection = ..., step: float = ...) -> AcousticMaps[np.ndarray]: ...


@returns_input_kind
def vggcf(
    gcc: Any,
    camera: Camera,
    setup: AcousticSetup,
    depths: Any,
    face_box: Any,
    search_box: Any,
    selection: Selection = VGGCF,
    step: float = 3.0,
) -> Any:
    """vgGCF of the GCC of the last m1 audio frames (m1, P, width), oldest first.

    The face box (x, y, w, h) pixels chooses the (t, k) on its grid at `depths`; the maps are then
    evaluated at those (t, k) over the search box's grid (a 120 x 120 box gives (m2, 40, 40)). Without a
    face (`face_box` None) the search box guides itself: stGCF over the search image (the paper's fallback).
    The `AcousticMaps` hold float64 maps in the kind of the array arguments, on the GCC's device.
    """
    device = device_of(gcc, depths)
    g = as_tensor(gcc, "gcc", device=device)
    setup.check_gcc(g)
    d = as_tensor(depths, "depths", torch.float64, device)
    search_uv = box_grid(*_box(search_box, "search_box"), step, device=device)
    guide_uv = search_uv if face_box is None else box_grid(*_box(face_box, "face_box"), step, device=device)
    n_guide = guide_uv.shape[0] * guide_uv.shape[1]
    uv = torch.cat([guide_uv.reshape(-1, 2), search_uv.reshape(-1, 2)])
    points = camera.depth_planes(uv, d)  # (D, guide + search, 3)
    guide, search = points[:, :n_guide], points[:, n_guide:]
    n_frames, n_pairs = g.shape[:2]
    columns = gcc_columns(g)  # (P width, m1), oldest first
    w = selection.weights(n_frames, device)  # t = 0 (newest) first
    guide_index = setup.lag_index(guide, flat=True, dtype=torch.int32).reshape(-1, n_pairs)
    sums = lookup_matrix(guide_index, columns.shape[0]) @ columns
    guide_maps = sums.T.reshape(n_frames, *guide.shape[:2]).flip(0) * (w / n_pairs)[:, None, None]
    guide_maps = guide_maps * setup.mask(guide)
    t, k, scores = selection.choose(guide_maps.amax(dim=-1))
    # stage 2 at the chosen (t, k): one look-up table per distinct depth, read for all its frames at once
    maps = torch.empty(len(t), search.shape[1], dtype=torch.float64, device=device)
    depths_used, which = torch.unique(k, return_inverse=True)
    for j, flat in enumerate(setup.lag_index(search[depths_used], flat=True, dtype=torch.int32)):
        i = torch.nonzero(which == j)[:, 0]
        maps[i] = (lookup_matrix(flat, columns.shape[0]) @ columns.index_select(1, n_frames - 1 - t[i])).T
    maps = maps * (w[t] / n_pairs)[:, None]
    maps = maps * setup.mask(search[k])
    maps = maps.reshape(-1, *search_uv.shape[:2])
    return _result(maps, search_uv, t, k, scores, d, selection.depth_rule)


def _box(box: Any, name: str) -> tuple[float, float, float, float]:
    values = np.asarray(box, dtype=np.float64).reshape(-1)
    if values.shape != (4,) or not np.isfinite(values).all() or values[2] <= 0 or values[3] <= 0:
        raise ValueError(f"{name}: expected (x, y, w, h) pixels with w, h > 0, got {box!r}")
    return tuple(float(v) for v in values)  # type: ignore[return-value]
