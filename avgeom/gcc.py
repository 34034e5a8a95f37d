"""GCC-PHAT of microphone pairs, batched over frames and pairs.

For windowed frames x_i, x_j of N samples, zero-padded to n = 2N (no circular wrap-around):

    GCC_ij[l] = irfft(X_i conj(X_j) / |X_i conj(X_j)|)[l],   l = -max_lag ... +max_lag

with numpy's inverse-FFT scale, so identical frames give 1.0 at lag 0 (the reference's scale, which
its map normalisation (G + 0.01) / 0.51 assumes). The peak sits at +tau_ij * fs when mic i hears the
source later than mic j. Output index k holds lag k - max_lag.

``upsample = r`` evaluates the same band-limited GCC every 1/r sample (the spectrum zero-padded, its
Nyquist bin split, scaled so the values at whole lags are unchanged): index k then holds lag
(k - r max_lag) / r samples, i.e. a GCC at the "lag rate" r fs. This is the reference's `interp`
argument, which its callers leave at 1; GCF look-ups at the lag rate give fractional-delay maps.

Since |X_i conj(X_j)| = |X_i| |X_j|, PHAT is applied once per channel (X / |X|, 0 where X = 0): one rFFT
per channel and frame, one product and one inverse FFT per pair. Silent or zero frames give zeros.
"""

from __future__ import annotations

from numbers import Integral
from typing import Any, overload

import numpy as np
import torch

from ._convert import NumpyLike, as_tensor, returns_input_kind
from .mics import checked_pairs


@overload
def gcc_phat(frames: torch.Tensor, pairs: Any = ..., max_lag: int | None = ...,
             upsample: int = ...) -> torch.Tensor: ...

@overload
def gcc_phat(frames: NumpyLike, pairs: Any = ..., max_lag: int | None = ..., upsample: int = ...) -> np.ndarray: ...


@returns_input_kind
def gcc_phat(frames: Any, pairs: Any = None, max_lag: int | None = None, upsample: int = 1) -> Any:
    """GCC-PHAT of windowed frames (..., M, N) for pairs (P, 2) -> (..., P, 2 r max_lag + 1), r = `upsample`.

    `pairs` defaults to all i < j; `max_lag` (samples, at most N - 1) defaults to N - 1. Pass the
    geometry's bound (`max_lag_samples`) to keep only the lags a source can produce. The output has the
    frames' floating dtype. Raises ValueError on NaN or infinite samples.
    A frame and its copy delayed by 3 samples peak at lag -3 for pair (0, 1) (mic 0 hears it first):

    >>> x = np.random.default_rng(0).standard_normal(640)
    >>> frames = np.stack([x, np.roll(x, 3)])[None] * np.hamming(640)
    >>> g = gcc_phat(frames, max_lag=10)
    >>> g.shape, int(g[0, 0].argmax()) - 10
    ((1, 1, 21), -3)
    """
    x = as_tensor(frames, "frames")
    if x.ndim < 2:
        raise ValueError(f"frames: expected shape (..., M, N) (channels, samples last), got {tuple(x.shape)}")
    n_mics, n = x.shape[-2:]
    if max_lag is None:
        max_lag = n - 1
    if not (isinstance(max_lag, Integral) and 0 <= max_lag < n):
        raise ValueError(f"max_lag: expected an integer in [0, {n - 1}] for frames of {n} samples, got {max_lag!r}")
    if not (isinstance(upsample, Integral) and upsample >= 1):
        raise ValueError(f"upsample: expected an integer >= 1, got {upsample!r}")
    if not torch.isfinite(x).all():
        raise ValueError("frames: contains NaN or infinite samples")
    try:
        i, j = checked_pairs(pairs, n_mics).unbind(-1)
    except ValueError as exc:
        raise ValueError(f"{exc}; frames have {n_mics} channels on axis -2") from None
    if x.numel() == 0:
        return x.new_zeros((*x.shape[:-2], i.numel(), 2 * int(max_lag) * int(upsample) + 1))
    i, j = i.to(x.device), j.to(x.device)
    spectrum = torch.fft.rfft(x, n=2 * n).sgn()  # PHAT per channel; sgn(0) = 0
    cross = spectrum.index_select(-2, i) * spectrum.conj().resolve_conj().index_select(-2, j)
    if upsample > 1:
        cross[..., -1] *= 0.5  # the Nyquist bin becomes two bins of the longer transform
    size, keep = 2 * n * int(upsample), int(max_lag) * int(upsample)
    cc = torch.fft.irfft(cross, n=size)
    if upsample > 1:
        cc = cc * upsample
    return torch.cat([cc[..., size - keep:], cc[..., : keep + 1]], dim=-1)
