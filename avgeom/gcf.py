"""The Global Coherence Field: the mean over microphone pairs of their GCC at each point's delays.

    GCF_t(q) = (1 / P) sum_p GCC_t[p, index(q, p)]

`gcf` and `GCFOperator` read the GCC at integer lag indices (a `LagTable`), the reference's semantics.
`GCFOperator` is the fast path for a lag table used many times (a camera grid): it stores the look-ups
as one sparse matrix (points x pair-lags), and, where neighbouring points share most of their lags, only
the lags that change from one point to the next along a grid axis, followed by a cumulative sum (about a
sixth to a quarter of the look-ups on AV16.3's 3 px image grids).

`gcf_fractional` and `gcf_at` read the GCC between lags (linear or Catmull-Rom cubic interpolation) and
are differentiable with respect to the delays, hence to source points, microphone positions and, through
a camera, to pixels and depths.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, overload

import numpy as np
import torch

from ._checks import check_rate
from ._convert import NumpyLike, as_tensor, device_of, returns_input_kind
from .tdoa import SPEED_OF_SOUND, LagTable, tdoa

_CHUNK = 4096
"""Points per block in `gcf_fractional`, bounding its (frames, points, pairs, taps) temporaries."""
_SAMPLE = 1 << 20
"""Lag-table entries sampled per point axis to choose the axis of the change encoding."""


class GCFOperator:
    """The integer-lag GCF of a fixed lag table, precomputed as a sparse matrix.

    Parameters
    ----------
    lag_index : (..., P) integers in [0, width), or a `LagTable`
        GCC lag-axis index of each point and pair.
    width : int
        Lags per GCC row, 2 max_lag + 1 (checked against a `LagTable`).
    mask : (...) bool, optional
        False for points whose value is set to 0 (the reference's room mask).
    encoding : {"auto", "rows", "diff"}
        "rows": one sparse row of P look-ups per point. "diff": the first point of each line along the
        point axis with the fewest lag changes (counted on evenly spaced lines, at most 2^20 entries per
        axis) reads all P lags, the others only the changes, then a cumulative sum (rows when no axis has
        two points). "auto" picks the one with fewer look-ups.

    Calling it on GCC frames (T, P, width) gives the GCF (T, ...) in the GCC's dtype, equal to the plain
    sum to float64 rounding.
    """

    def __init__(self, lag_index: Any, width: int, mask: Any = None, encoding: str = "auto") -> None:
        idx = _checked_index(lag_index, width)
        self.shape = tuple(idx.shape[:-1])
        self.pairs, self.width = idx.shape[-1], width
        self.mask = None if mask is None else _checked_mask(mask, self.shape)
        if encoding not in ("auto", "rows", "diff"):
            raise ValueError(f"encoding: expected 'auto', 'rows' or 'diff', got {encoding!r}")
        diff = None if encoding == "rows" else _diff_axis(idx, self.mask, force=encoding == "diff")
        self.axis = None if diff is None else diff[0]
        if diff is None:
            flat = idx.reshape(-1, self.pairs).to(torch.int32) + torch.arange(
                self.pairs, device=idx.device, dtype=torch.int32) * width
            keep = None if self.mask is None else self.mask.reshape(-1)
            self.matrix = _rows_matrix(flat, self.pairs * width, keep)
        else:
            self.matrix = _diff_matrix(idx, *diff, width)
        self._moved: dict[str, tuple[torch.Tensor, torch.Tensor | None]] = {}

    @property
    def nnz(self) -> int:
        """Look-ups per GCC frame."""
        return self.matrix.values().numel()

    def _tables_on(self, device: torch.device) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The look-up matrix and mask on `device`, moved there once and kept."""
        if self.matrix.device != device:
            key = str(device)
            if key not in self._moved:
                self._moved[key] = (self.matrix.to(device), None if self.mask is None else self.mask.to(device))
            return self._moved[key]
        return self.matrix, self.mask

    @overload
    def __call__(self, gcc: torch.Tensor, dtype: torch.dtype | None = ...) -> torch.Tensor: ...
    @overload
    def __call__(self, gcc: NumpyLike, dtype: torch.dtype | None = ...) -> np.ndarray: ...

    @returns_input_kind
    def __call__(self, gcc: Any, dtype: torch.dtype | None = None) -> Any:
        """GCF (T, ...) of GCC frames (T, P, width), in `dtype` (default the GCC's; sums run in float64), on
        the GCC's device."""
        g = as_tensor(gcc, "gcc")
        if g.ndim != 3 or g.shape[1:] != (self.pairs, self.width):
            raise ValueError(f"gcc: expected shape (T, {self.pairs}, {self.width}), got {tuple(g.shape)}")
        matrix, mask = self._tables_on(g.device)
        out = matrix @ gcc_columns(g)  # (Q, T); with the change encoding (lines + Q, T), see `_diff_matrix`
        if self.axis is not None:
            n, along = len(self.shape), self.shape[self.axis]
            n_lines = math.prod(self.shape) // along
            lines = out[n_lines:].reshape(n_lines, along, -1)
            lines[:, 0] += out[:n_lines]  # the first point of a line reads all its lags, the others their changes
            out = lines.cumsum(1).reshape(*_moved(self.shape, self.axis), -1).movedim(n - 1, self.axis)
        out = out.reshape(*self.shape, -1).movedim(-1, 0) / self.pairs
        if mask is not None:
            out = out * mask
        return out.to(dtype or g.dtype)


@overload
def gcf(gcc: torch.Tensor, lag_index: Any, paired: bool = ...) -> torch.Tensor: ...

@overload
def gcf(gcc: NumpyLike, lag_index: Any, paired: bool = ...) -> np.ndarray: ...


@returns_input_kind
def gcf(gcc: Any, lag_index: Any, paired: bool = False) -> Any:
    """GCF of GCC frames (T, P, L) at integer lag indices (..., P) -> (T, ...): the mean over pairs.

    `lag_index` holds GCC lag-axis indices (lag + max_lag), or is a `LagTable`. With ``paired=True`` it
    has a leading axis of T, (T, ..., P), and frame t is read only at table t. For a table used more than
    once, build a `GCFOperator` and call it instead.
    >>> g = np.zeros((1, 2, 5)); g[0, 0, 1] = 1.0; g[0, 1, 3] = 0.5
    >>> gcf(g, np.array([[1, 3], [0, 0]]))  # two points: (1 + 0.5) / 2 and 0
    array([[0.75, 0.  ]])
    """
    g = as_tensor(gcc, "gcc")
    if g.ndim != 3:
        raise ValueError(f"gcc: expected shape (T, P, lags), got {tuple(g.shape)}")
    if not paired:
        return GCFOperator(lag_index, g.shape[-1], encoding="rows")(g)
    idx = _checked_index(lag_index, g.shape[-1])
    n_frames, n_pairs, width = g.shape
    if idx.ndim < 2 or idx.shape[0] != n_frames or idx.shape[-1] != n_pairs:
        raise ValueError(f"lag_index: expected shape ({n_frames}, ..., {n_pairs}) with paired=True, "
                         f"got {tuple(idx.shape)}")
    flat = idx.to(g.device) + torch.arange(n_pairs, device=g.device) * width
    columns = gcc_columns(g)
    out = [(lookup_matrix(flat[t].reshape(-1, n_pairs), columns.shape[0]) @ columns[:, t]) for t in range(n_frames)]
    return (torch.stack(out) / n_pairs).reshape(idx.shape[:-1]).to(g.dtype)


def gcc_columns(gcc: torch.Tensor) -> torch.Tensor:
    """GCC frames (T, P, width) as float64 columns (P width, T): the right operand of a look-up matrix."""
    frames = gcc.reshape(gcc.shape[0], -1)
    return torch.empty(frames.shape[::-1], dtype=torch.float64, device=gcc.device).copy_(frames.T)


def lookup_matrix(flat: torch.Tensor, n_cols: int) -> torch.Tensor:
    """Sparse (Q, n_cols) matrix of ones at flat pair-lag positions (Q, P) (int32 or int64; lag index + p width):
    times `gcc_columns` it sums each point's P look-ups, for every frame at once. No range check."""
    return _rows_matrix(flat, n_cols, None)


@overload
def gcf_fractional(gcc: torch.Tensor, position: Any, kernel: str = ...) -> torch.Tensor: ...

@overload
def gcf_fractional(gcc: Any, position: torch.Tensor, kernel: str = ...) -> torch.Tensor: ...

@overload
def gcf_fractional(gcc: NumpyLike, position: NumpyLike, kernel: str = ...) -> np.ndarray: ...


@returns_input_kind
def gcf_fractional(gcc: Any, position: Any, kernel: str = "cubic") -> Any:
    """GCF of GCC frames (T, P, L) at fractional lag-axis positions (..., P) -> (T, ...), differentiable.

    `position` is lag + max_lag in (possibly fractional) samples of the GCC's lag axis; values between
    lags are interpolated with `kernel` "linear" or "cubic" (Catmull-Rom: exact at whole lags, continuous
    first derivative). Positions outside [0, L - 1] read the edge value.
    >>> g = np.zeros((1, 1, 5)); g[0, 0, 2] = 1.0
    >>> gcf_fractional(g, np.array([[2.0], [2.5]]), kernel="linear")
    array([[1. , 0.5]])
    """
    device = device_of(gcc, position)
    g = as_tensor(gcc, "gcc", device=device)
    x = as_tensor(position, "position", device=device)
    if g.ndim != 3 or x.ndim == 0 or x.shape[-1] != g.shape[1]:
        raise ValueError(
            f"gcc, position: expected (T, P, lags) and (..., P), got {tuple(g.shape)} and {tuple(x.shape)}")
    dtype = torch.promote_types(g.dtype, x.dtype)
    g, x = g.to(dtype), x.to(dtype)
    n_pairs, width = g.shape[1:]
    table = g.reshape(g.shape[0], -1)
    offset = (torch.arange(n_pairs, device=x.device) * width)[:, None]
    blocks = []
    for block in x.reshape(-1, n_pairs).split(_CHUNK):
        idx, w = _taps(block, width, kernel)
        blocks.append((table[:, idx + offset] * w).sum((-1, -2)) / n_pairs)
    return torch.cat(blocks, dim=1).reshape(g.shape[0], *x.shape[:-1])


@overload
def gcf_at(gcc: torch.Tensor, points: Any, mic_positions: Any, lag_rate: float, pairs: Any = ..., c: float = ...,
           kernel: str = ...) -> torch.Tensor: ...

@overload
def gcf_at(gcc: Any, points: torch.Tensor, mic_positions: Any, lag_rate: float, pairs: Any = ..., c: float = ...,
           kernel: str = ...) -> torch.Tensor: ...

@overload
def gcf_at(gcc: Any, points: Any, mic_positions: torch.Tensor, lag_rate: float, pairs: Any = ..., c: float = ...,
           kernel: str = ...) -> torch.Tensor: ...

@overload
def gcf_at(gcc: NumpyLike, points: NumpyLike, mic_positions: NumpyLike, lag_rate: float, pairs: Any = ...,
           c: float = ..., kernel: str = ...) -> np.ndarray: ...


@returns_input_kind
def gcf_at(
    gcc: Any,
    points: Any,
    mic_positions: Any,
    lag_rate: float,
    pairs: Any = None,
    c: float = SPEED_OF_SOUND,
    kernel: str = "cubic",
) -> Any:
    """GCF of GCC frames (T, P, L) at the exact delays of `points` (..., 3) -> (T, ...), differentiable
    with respect to the points and the microphone positions (M, 3).

    `lag_rate` is the rate of the GCC's lag axis in Hz: the sample rate times `gcc_phat`'s `upsample`;
    the zero lag is the middle of the L lags. See `gcf_fractional` for `kernel`.
    >>> mics = np.array([[0.0, 0.0, 0.0], [0.34, 0.0, 0.0]])
    >>> g = np.zeros((1, 1, 41)); g[0, 0, 20 + 16] = 1.0  # the GCC of a source 1 ms farther from mic 0
    >>> gcf_at(g, np.array([[1.0, 0.0, 0.0]]), mics, 16000.0)
    array([[1.]])
    """
    g = as_tensor(gcc, "gcc", device=device_of(gcc, points, mic_positions))
    if g.ndim != 3 or g.shape[-1] % 2 == 0:
        raise ValueError(f"gcc: expected shape (T, P, 2 max_lag + 1), got {tuple(g.shape)}")
    lag_rate = check_rate(lag_rate, "lag_rate")
    return gcf_fractional(g, tdoa(points, mic_positions, pairs, c) * lag_rate + (g.shape[-1] - 1) / 2, kernel)


def _taps(x: torch.Tensor, width: int, kernel: str) -> tuple[torch.Tensor, torch.Tensor]:
    """Interpolation taps at positions x (..., P): indices and weights (..., P, K), edges replicated."""
    x = x.clamp(0, width - 1)
    base = x.detach().floor()
    t = (x - base)[..., None]
    if kernel == "linear":
        steps = torch.tensor([0, 1], device=x.device)
        w = torch.cat([1 - t, t], dim=-1)
    elif kernel == "cubic":
        steps = torch.tensor([-1, 0, 1, 2], device=x.device)
        t2, t3 = t * t, t * t * t
        w = torch.cat([-t3 + 2 * t2 - t, 3 * t3 - 5 * t2 + 2, -3 * t3 + 4 * t2 + t, t3 - t2], dim=-1) / 2
    else:
        raise ValueError(f"kernel: expected 'linear' or 'cubic', got {kernel!r}")
    idx = (base.to(torch.int64)[..., None] + steps).clamp(0, width - 1)
    return idx, w


def _checked_index(lag_index: Any, width: int) -> torch.Tensor:
    """Integer GCC lag-axis indices in [0, width) as int32 (int16 kept), compact for large grids; a
    `LagTable` is checked against `width`."""
    if isinstance(lag_index, LagTable):
        lag_index.check(lag_index.lag_rate, width)
        lag_index = lag_index.index
    idx = torch.as_tensor(lag_index)
    if idx.dtype.is_floating_point or idx.is_complex() or idx.dtype == torch.bool or idx.ndim == 0:
        raise ValueError(f"lag_index: expected integer GCC lag indices (..., P), got {idx.dtype} {tuple(idx.shape)}")
    lo, hi = (int(v) for v in torch.aminmax(idx)) if idx.numel() else (0, 0)
    if lo < 0 or hi >= width:
        raise ValueError(f"lag_index: values in [{lo}, {hi}] outside the GCC's {width} lags [0, {width - 1}]")
    if width * max(1, idx.shape[-1]) >= 2**31:
        raise ValueError(f"lag_index: {idx.shape[-1]} pairs of {width} lags do not fit one look-up matrix")
    return idx if idx.dtype in (torch.int16, torch.int32) else idx.to(torch.int32)


def _checked_mask(mask: Any, shape: tuple[int, ...]) -> torch.Tensor:
    m = torch.as_tensor(mask)
    if m.dtype != torch.bool or tuple(m.shape) != shape:
        raise ValueError(f"mask: expected bool of shape {shape}, got {m.dtype} {tuple(m.shape)}")
    return m


def _diff_axis(idx: torch.Tensor, mask: torch.Tensor | None, force: bool) -> tuple[int, torch.Tensor] | None:
    """The point axis along which the fewest lags change between neighbours (counted on `_line_sample`),
    with the positions of its changes (`_changes`), if encoding them takes fewer look-ups than one row per
    (unmasked) point, or if `force`; None otherwise or when no axis has two points."""
    shape, n_pairs = idx.shape[:-1], idx.shape[-1]
    estimates = []
    for a in range(len(shape)):
        if shape[a] > 1:
            sample = _line_sample(idx, a)
            changes = int(torch.count_nonzero(sample.narrow(a, 1, shape[a] - 1) != sample.narrow(a, 0, shape[a] - 1)))
            lines, sampled = math.prod(shape) // shape[a], sample[..., 0].numel() // shape[a]
            estimates.append((lines * (n_pairs + 2 * changes / sampled), a))
    if not estimates:
        return None
    axis = min(estimates)[1]
    at = _changes(idx, axis)
    nnz = n_pairs * math.prod(shape) // shape[axis] + 2 * at.numel()
    rows_nnz = n_pairs * (math.prod(shape) if mask is None else int(mask.sum()))
    return (axis, at) if force or nnz < rows_nnz else None


def _line_sample(idx: torch.Tensor, axis: int) -> torch.Tensor:
    """Whole lines along `axis` of the lag table (..., P), every s-th along the other point axes, with the
    smallest s that keeps the sample to `_SAMPLE` entries (the whole table when it is that small)."""
    shape = idx.shape[:-1]
    others, line = [n for b, n in enumerate(shape) if b != axis], shape[axis] * idx.shape[-1]
    step = 1
    while step < max(others, default=1) and math.prod(-(-n // step) for n in others) * line > _SAMPLE:
        step += 1
    return idx[tuple(slice(None) if b == axis else slice(None, None, step) for b in range(len(shape)))]


def _changes(idx: torch.Tensor, axis: int) -> torch.Tensor:
    """Flat positions (N,) int64, ascending, of the lags (..., P) that differ from the previous point's along
    `axis`, in the table's layout with `axis` moved to -2."""
    moved = idx.movedim(axis, -2)
    changed = torch.empty(moved.shape, dtype=torch.bool, device=idx.device)
    changed[..., 0, :] = False
    torch.ne(moved[..., 1:, :], moved[..., :-1, :], out=changed[..., 1:, :])
    return changed.reshape(-1).nonzero()[:, 0]


def _moved(shape: tuple[int, ...], axis: int) -> tuple[int, ...]:
    return (*shape[:axis], *shape[axis + 1:], shape[axis])


def _rows_matrix(flat: torch.Tensor, n_cols: int, keep: torch.Tensor | None) -> torch.Tensor:
    """CSR matrix with one row of ones per point at its flat pair-lag columns; empty rows where not kept.
    Columns are sorted within a row since pair p owns columns [p width, (p + 1) width)."""
    n_rows, n_pairs = flat.shape
    counts = torch.full((n_rows,), n_pairs, dtype=torch.int64, device=flat.device)
    if keep is not None:
        keep = keep.to(flat.device)
        counts = counts * keep
        flat = flat[keep]
    crow = torch.cat([counts.new_zeros(1), counts.cumsum(0)])
    return _csr(crow, flat.reshape(-1), torch.ones(flat.numel(), dtype=torch.float64, device=flat.device), n_rows,
                n_cols)


def _diff_matrix(idx: torch.Tensor, axis: int, at: torch.Tensor, width: int) -> torch.Tensor:
    """CSR matrix (lines + Q, P width) of the lag table `idx` (..., P) encoded by the positions `at` of its
    changes along `axis` (`_changes`). Its first `lines` rows hold the P lags (+1) of the first point of
    each line; then one row per point, in the order of the point shape with `axis` moved last, holds +1 at
    the new and -1 at the old lag of each pair that changed there (nothing for the first point of a line).

    Sort-free: the changes are already in CSR order (row, then pair; per pair the lower column first) and
    each row's offset is twice the number of changes before it (`searchsorted`)."""
    n_pairs, n = idx.shape[-1], idx.shape[axis]
    device = idx.device
    table = idx.movedim(axis, -2).reshape(-1, n, n_pairs)  # a copy unless `axis` is already the last point axis
    lines = table.shape[0]
    n_first, flat = lines * n_pairs, table.reshape(-1)
    pair_offset = torch.arange(n_pairs, device=device, dtype=torch.int32) * width
    col = torch.empty(n_first + 2 * at.numel(), dtype=torch.int32, device=device)
    torch.add(table[:, 0], pair_offset, out=col[:n_first].view(lines, n_pairs))
    new, old = flat.index_select(0, at), flat.index_select(0, at - n_pairs)
    offset = torch.remainder(at, n_pairs).to(torch.int32).mul_(width)
    pairs_col = col[n_first:].view(-1, 2)
    torch.add(torch.minimum(new, old), offset, out=pairs_col[:, 0])
    torch.add(torch.maximum(new, old), offset, out=pairs_col[:, 1])
    val = torch.ones(col.numel(), dtype=torch.float64, device=device)
    signs = val[n_first:].view(-1, 2)
    signs[:, 0].masked_fill_(new > old, -1.0)  # of the lower column's entry: +1 when it is the new lag
    torch.neg(signs[:, 0], out=signs[:, 1])
    del table, flat, new, old, offset
    row_start = torch.arange(lines * n + 1, device=device) * n_pairs
    crow = torch.cat([torch.arange(lines, device=device) * n_pairs, n_first + 2 * torch.searchsorted(at, row_start)])
    return _csr(crow, col, val, lines + lines * n, n_pairs * width)


def _csr(crow: torch.Tensor, col: torch.Tensor, val: torch.Tensor, n_rows: int, n_cols: int) -> torch.Tensor:
    index = torch.int32 if max(n_cols, val.numel()) < 2**31 else torch.int64
    with warnings.catch_warnings():  # "sparse CSR support is in beta": we use only construction and matmul
        warnings.simplefilter("ignore", UserWarning)
        return torch.sparse_csr_tensor(crow.to(index), col.to(index), val, (n_rows, n_cols), check_invariants=False)
