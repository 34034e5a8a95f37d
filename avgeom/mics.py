"""Microphone arrays: positions and the pairs GCC-PHAT and the GCF use."""

from __future__ import annotations

from typing import Any

import torch

from ._convert import as_tensor


def all_pairs(num_mics: int) -> torch.Tensor:
    """Every pair (i, j), i < j, in lexicographic order: (P, 2) int64, P = M (M - 1) / 2.
    >>> all_pairs(3).tolist()
    [[0, 1], [0, 2], [1, 2]]
    """
    if num_mics < 2:
        raise ValueError(f"num_mics: expected at least 2 microphones, got {num_mics}")
    return torch.combinations(torch.arange(num_mics), r=2)


def checked_pairs(pairs: Any, num_mics: int) -> torch.Tensor:
    """Pairs (P, 2) int64 of two distinct mic indices in [0, num_mics); all i < j when `pairs` is None.

    The one pair check of the library: a ValueError names `pairs` for float, empty, out-of-range or
    (i, i) pairs (a mic paired with itself has no delay to measure).
    >>> checked_pairs([[0, 0]], 4)
    Traceback (most recent call last):
    ...
    ValueError: pairs: a pair (i, i) pairs a microphone with itself; expected two distinct mics
    """
    if pairs is None:
        return all_pairs(num_mics)
    p = torch.as_tensor(pairs)
    if p.dtype.is_floating_point or p.is_complex() or p.dtype == torch.bool or p.ndim != 2 or p.shape[1] != 2 \
            or p.shape[0] == 0:
        raise ValueError(f"pairs: expected integer indices of shape (P, 2), got {p.dtype} {tuple(p.shape)}")
    p = p.to(torch.int64)
    if (p < 0).any() or (p >= num_mics).any():
        raise ValueError(f"pairs: mic index out of range for {num_mics} microphones (channels)")
    if (p[:, 0] == p[:, 1]).any():
        raise ValueError("pairs: a pair (i, i) pairs a microphone with itself; expected two distinct mics")
    return p


class MicArray:
    """Microphone positions (M, 3) in world metres and the pairs (P, 2) used; all pairs by default."""

    def __init__(self, positions: Any, pairs: Any = None) -> None:
        pos = as_tensor(positions, "positions", torch.float64)
        if pos.ndim != 2 or pos.shape[1] != 3 or pos.shape[0] < 2:
            raise ValueError(f"positions: expected shape (M, 3) with M >= 2, got {tuple(pos.shape)}")
        if not torch.isfinite(pos).all():
            raise ValueError("positions: contains NaN or infinite values")
        self.positions = pos
        self.pairs = checked_pairs(pairs, pos.shape[0])

    def __len__(self) -> int:
        return self.positions.shape[0]

    def spacing(self) -> torch.Tensor:
        """Distance between the mics of each pair, (P,) metres."""
        return (self.positions[self.pairs[:, 0]] - self.positions[self.pairs[:, 1]]).norm(dim=-1)

    def __repr__(self) -> str:
        return f"MicArray({len(self)} mics, {self.pairs.shape[0]} pairs)"
