"""Time differences of arrival and the integer lag tables the GCF reads.

tau_ij(p) = (|p - m_i| - |p - m_j|) / c seconds: positive when the source is farther from mic i, where
the GCC-PHAT of pair (i, j) peaks at lag +tau_ij * fs samples (see `gcc_phat`).

Rates: `fs` is always the audio sample rate; `lag_rate` is the rate of a GCC's lag axis, fs times
`gcc_phat`'s `upsample` (equal to fs without upsampling). Lag tables and fractional GCF look-ups are at the
lag rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, overload

import numpy as np
import torch

from ._checks import check_rate
from ._convert import NumpyLike, as_tensor, device_of, returns_input_kind
from .mics import checked_pairs

SPEED_OF_SOUND = 340.0
"""Speed of sound in m/s, the paper's value; every function takes `c` as a parameter."""

_CHUNK = 1 << 13
"""Points per block when building a lag table: its (points, pairs) float64 buffer, 8 MB for 120 pairs, stays
in cache (blocks of 65,536 points took twice as long on the 5 cm AV16.3 lattice, `benchmarks/bench_grid.py`)."""


@overload
def tdoa(points: torch.Tensor, mic_positions: Any, pairs: Any = ..., c: float = ...) -> torch.Tensor: ...

@overload
def tdoa(points: Any, mic_positions: torch.Tensor, pairs: Any = ..., c: float = ...) -> torch.Tensor: ...

@overload
def tdoa(points: NumpyLike, mic_positions: NumpyLike, pairs: Any = ..., c: float = ...) -> np.ndarray: ...


@returns_input_kind
def tdoa(points: Any, mic_positions: Any, pairs: Any = None, c: float = SPEED_OF_SOUND) -> Any:
    """TDOA of sources at `points` (..., 3) for mic pairs (P, 2) -> (..., P) seconds.

    `mic_positions` (M, 3) metres; `pairs` defaults to all i < j. Differentiable with respect to both
    the points and the microphone positions (except at a microphone, where a distance has no gradient).
    numpy in, numpy out; float32 stays float32; runs on the tensors' device:

    >>> mics = np.array([[0.0, 0.0, 0.0], [0.34, 0.0, 0.0]])
    >>> tdoa(np.array([[1.0, 0.0, 0.0]]), mics) * 1e3  # 0.34 m closer to mic 1: 1 ms
    array([[1.]])
    """
    c = check_rate(c, "c")
    device = device_of(points, mic_positions)
    X = as_tensor(points, "points", device=device)
    m = as_tensor(mic_positions, "mic_positions", device=device)
    if X.ndim == 0 or X.shape[-1] != 3:
        raise ValueError(f"points: expected shape (..., 3), got {tuple(X.shape)}")
    m = _check_mics(m)
    dtype = torch.promote_types(X.dtype, m.dtype)
    pairs = checked_pairs(pairs, m.shape[0])
    return path_differences(X.to(dtype), m.to(dtype), pairs, 1.0 / c)


def path_differences(points: torch.Tensor, mics: torch.Tensor, pairs: torch.Tensor, scale: float,
                     offset: torch.Tensor | None = None) -> torch.Tensor:
    """scale (|p - m_i| - |p - m_j|) + offset for points (..., 3) and checked pairs (P, 2) -> (..., P).

    The differences are one product of the scaled distances with the pairs' +1 / -1 incidence matrix
    (exact: one non-zero term on each side), plus `offset` (P,) if given. scale = 1 / c gives
    the TDOA in seconds, fs / c the delay in samples.
    """
    d = torch.cdist(points.reshape(-1, 3), mics, compute_mode="donot_use_mm_for_euclid_dist") * scale
    out = d @ incidence_matrix(mics.shape[0], pairs, d)
    if offset is not None:
        out += offset.to(d.dtype)
    return out.reshape(*points.shape[:-1], pairs.shape[0])


def incidence_matrix(n_mics: int, pairs: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """(M, P) matrix with +1 at (i, p) and -1 at (j, p) for pair p = (i, j), in the dtype and on the device
    of `like`."""
    incidence = torch.zeros(n_mics, pairs.shape[0], dtype=like.dtype, device=like.device)
    column = torch.arange(pairs.shape[0], device=like.device)
    pairs = pairs.to(like.device)
    incidence[pairs[:, 0], column] += 1
    incidence[pairs[:, 1], column] -= 1
    return incidence


def max_lag_samples(mic_positions: Any, fs: float, pairs: Any = None, c: float = SPEED_OF_SOUND) -> int:
    """Largest |rint(tau * fs)| the geometry allows: ceil(max |m_i - m_j| * fs / c) samples at `fs` Hz.

    `pairs` defaults to all i < j. AV16.3 (1.0 m largest spacing, 16 kHz, 340 m/s): 48.
    >>> max_lag_samples(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), 16000)
    48
    """
    fs, c = check_rate(fs, "fs"), check_rate(c, "c")
    m = _check_mics(as_tensor(mic_positions, "mic_positions", torch.float64, torch.device("cpu")))
    i, j = checked_pairs(pairs, m.shape[0]).unbind(-1)
    spacing = float((m[i] - m[j]).norm(dim=-1).max())
    return math.ceil(spacing * fs / c - 1e-9)


@dataclass(frozen=True)
class LagTable:
    """Integer TDOAs ``rint(tau * lag_rate)`` (..., P) int64 lags (numpy or torch, as `lag_table` was
    given) for GCC frames whose lag axis runs at `lag_rate` Hz keeping lags -max_lag ... +max_lag; `index`
    is the position on the GCC lag axis (lag + max_lag)."""

    lags: Any
    lag_rate: float
    max_lag: int

    @property
    def index(self) -> Any:
        """GCC lag-axis indices (..., P) int64, in [0, 2 max_lag]."""
        return self.lags + self.max_lag

    def check(self, lag_rate: float, width: int | None = None) -> None:
        """Raise ValueError unless this table fits GCC frames at `lag_rate` Hz of `width` lags."""
        if abs(lag_rate - self.lag_rate) > 1e-9 * self.lag_rate:
            raise ValueError(f"lag_rate: this lag table was built for a {self.lag_rate:g} Hz lag rate, not "
                             f"{lag_rate:g} Hz; build one per lag rate")
        if width is not None and width != 2 * self.max_lag + 1:
            raise ValueError(
                f"gcc: expected {2 * self.max_lag + 1} lags (max_lag {self.max_lag} of the lag table), got {width}")


@returns_input_kind
def lag_table(
    points: Any,
    mic_positions: Any,
    lag_rate: float,
    pairs: Any = None,
    c: float = SPEED_OF_SOUND,
    max_lag: int | None = None,
) -> LagTable:
    """Integer lags rint(tau * lag_rate) of `points` (..., 3) for GCC frames whose lag axis runs at
    `lag_rate` Hz, rounding half to even as numpy's rint (the reference's rint(tau fs + 640) agrees, 640
    being even).

    `max_lag` (lags at `lag_rate`) defaults to `max_lag_samples` at `lag_rate`; a smaller one raises if a
    lag exceeds it.
    >>> t = lag_table(np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 0.0], [0.34, 0.0, 0.0]]), 16000)
    >>> t.lags, t.max_lag, t.index
    (array([[16]]), 16, array([[32]]))
    """
    lag_rate, c = check_rate(lag_rate, "lag_rate"), check_rate(c, "c")
    device = device_of(points, mic_positions)
    X = as_tensor(points, "points", torch.float64, device)
    m = as_tensor(mic_positions, "mic_positions", torch.float64, device)
    if not torch.isfinite(X).all():
        raise ValueError("points: contains NaN or infinite values (e.g. pixels the camera cannot image)")
    pairs = checked_pairs(pairs, _check_mics(m).shape[0])
    bound = max_lag_samples(m, lag_rate, pairs, c)
    max_lag = bound if max_lag is None else max_lag
    lags = rounded_path_differences(X, m, pairs, lag_rate / c)
    if max_lag < bound and lags.numel() and int(lags.abs().max()) > max_lag:
        raise ValueError(f"max_lag: {max_lag} samples is less than the largest lag {int(lags.abs().max())}")
    return LagTable(lags, lag_rate, int(max_lag))


def rounded_path_differences(points: torch.Tensor, mics: torch.Tensor, pairs: torch.Tensor, scale: float,
                             offset: torch.Tensor | None = None, dtype: torch.dtype = torch.int64,
                             incidence: torch.Tensor | None = None) -> torch.Tensor:
    """rint(`path_differences`) as integers (..., P) of `dtype` (the caller makes sure they fit), the same
    arithmetic in blocks of `_CHUNK` points through one reused buffer.
    `incidence` is the pairs' `incidence_matrix` if the caller keeps one."""
    flat = points.reshape(-1, 3)
    out = torch.empty(flat.shape[0], pairs.shape[0], dtype=dtype, device=points.device)
    if incidence is None:
        incidence = incidence_matrix(mics.shape[0], pairs, flat)
    buffer = torch.empty(min(_CHUNK, flat.shape[0]), pairs.shape[0], dtype=flat.dtype, device=flat.device)
    for start in range(0, flat.shape[0], _CHUNK):
        block = flat[start:start + _CHUNK]
        d = torch.cdist(block, mics, compute_mode="donot_use_mm_for_euclid_dist").mul_(scale)
        value = torch.mm(d, incidence, out=buffer[:block.shape[0]])
        if offset is not None:
            value += offset.to(value.dtype)
        out[start:start + block.shape[0]] = value.round_()
    return out.reshape(*points.shape[:-1], pairs.shape[0])


def _check_mics(m: torch.Tensor) -> torch.Tensor:
    if m.ndim != 2 or m.shape[1] != 3 or m.shape[0] < 2:
        raise ValueError(f"mic_positions: expected shape (M, 3) with M >= 2, got {tuple(m.shape)}")
    return m
