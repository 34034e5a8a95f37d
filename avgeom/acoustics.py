"""The array side of the acoustic maps: microphones, pairs, rates and the box of valid sources.

`AcousticSetup` turns windowed audio frames into GCC-PHAT rows of a fixed width and world points into
the lag-axis indices those rows are read at, for every map, stream and tracker built on one array.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

import torch

from ._checks import check_rate
from ._convert import as_tensor, returns_input_kind
from .gcc import gcc_phat
from .grids import room_mask
from .mics import checked_pairs
from .tdoa import SPEED_OF_SOUND, incidence_matrix, max_lag_samples, rounded_path_differences

if TYPE_CHECKING:
    from .rig import Rig


@dataclass(frozen=True)
class AcousticSetup:
    """Microphones (M, 3) metres and pairs (P, 2), sample rate `fs` Hz, speed of sound `c` m/s, the box
    `source_box` (lo, hi) of valid sources (None: no mask), and `upsample`: GCC lags every 1/upsample sample.

    `max_lag` (samples) is the geometry's bound; GCC frames have ``2 max_lag upsample + 1`` lags at the
    lag rate ``fs upsample``.
    """

    mic_positions: torch.Tensor
    pairs: torch.Tensor
    fs: float
    c: float = SPEED_OF_SOUND
    source_box: tuple[torch.Tensor, torch.Tensor] | None = None
    upsample: int = 1
    max_lag: int = field(init=False)
    _tables: dict[str, _DeviceTables] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "fs", check_rate(self.fs, "fs"))
        object.__setattr__(self, "c", check_rate(self.c, "c"))
        m = as_tensor(self.mic_positions, "mic_positions", torch.float64)
        object.__setattr__(self, "mic_positions", m)
        object.__setattr__(self, "pairs", checked_pairs(self.pairs, m.shape[0]))
        object.__setattr__(self, "max_lag", max_lag_samples(m, self.fs, self.pairs, self.c))
        if not (isinstance(self.upsample, int) and self.upsample >= 1):
            raise ValueError(f"upsample: expected an integer >= 1, got {self.upsample!r}")

    @classmethod
    def from_rig(cls, rig: Rig, c: float = SPEED_OF_SOUND, upsample: int = 1) -> AcousticSetup:
        """The microphones, pairs, sample rate and source box of a `Rig`."""
        return cls(rig.mics.positions, rig.mics.pairs, float(rig.fs), c, rig.source_box, upsample)

    @property
    def lag_rate(self) -> float:
        """Rate of the GCC lag axis, Hz."""
        return self.fs * self.upsample

    @property
    def width(self) -> int:
        """Lags per GCC row."""
        return 2 * self.max_lag * self.upsample + 1

    @returns_input_kind
    def gcc(self, frames: Any) -> torch.Tensor:
        """GCC-PHAT of windowed frames (T, M, N) for this setup: (T, P, width), in the frames' dtype."""
        x = as_tensor(frames, "frames")
        if x.ndim != 3 or x.shape[1] != self.mic_positions.shape[0]:
            raise ValueError(f"frames: expected shape (T, {self.mic_positions.shape[0]}, N) (one channel per "
                             f"microphone), got {tuple(x.shape)}")
        return gcc_phat(x, self.pairs, self.max_lag, self.upsample)

    def check_gcc(self, gcc: torch.Tensor) -> None:
        """Raise ValueError unless `gcc` is (T, P, width) for this setup."""
        if gcc.ndim != 3 or tuple(gcc.shape[1:]) != (self.pairs.shape[0], self.width):
            raise ValueError(f"gcc: expected shape (T, {self.pairs.shape[0]}, {self.width}) for this setup "
                             f"(max_lag {self.max_lag}, upsample {self.upsample}), got {tuple(gcc.shape)}")

    @returns_input_kind
    def lag_index(self, points: Any, flat: bool = False, dtype: torch.dtype = torch.int64) -> torch.Tensor:
        """GCC lag-axis indices (..., P) of world points (..., 3) at this setup's lag rate, on the points'
        device, as `dtype` (int64; int16 halves a large grid's table again and always holds the indices
        without `flat`); with `flat`, positions in one GCC frame flattened to (P width,): index + p width
        for pair p. Non-finite points get the array centre's indices (`mask` excludes them)."""
        p = as_tensor(points, "points", torch.float64)
        if dtype not in (torch.int16, torch.int32, torch.int64) or (
                flat and torch.iinfo(dtype).max < self.width * self.pairs.shape[0]):
            raise ValueError(f"dtype: expected an integer type that holds the indices, got {dtype}")
        tables = self._tables_on(p.device)
        return rounded_path_differences(_finite_or_centre(p, tables.mics), tables.mics, tables.pairs,
                                        self.lag_rate / self.c, tables.flat_offset if flat else tables.offset, dtype,
                                        tables.incidence)

    def _tables_on(self, device: torch.device) -> _DeviceTables:
        """The microphones, pairs, their incidence matrix and the lag offsets on `device`, made once."""
        key = str(device)
        if key not in self._tables:
            mics, pairs = self.mic_positions.detach().to(device), self.pairs.to(device)
            offset = torch.full((pairs.shape[0],), float(self.max_lag * self.upsample), dtype=torch.float64,
                                device=device)
            flat_offset = offset + torch.arange(pairs.shape[0], device=device) * self.width
            self._tables[key] = _DeviceTables(mics, pairs, incidence_matrix(mics.shape[0], pairs, mics), offset,
                                              flat_offset)
        return self._tables[key]

    @returns_input_kind
    def mask(self, points: Any) -> torch.Tensor:
        """True for points (..., 3) that are finite and inside the source box (if the setup has one). Points
        a camera cannot image (NaN from `Camera.depth_planes`, e.g. off-image corners of a search crop at
        the image border) are masked: their GCF is 0, like points outside the source box."""
        points = as_tensor(points, "points")
        if self.source_box is None:
            return torch.isfinite(points).all(dim=-1)
        return room_mask(points, self.source_box)  # NaN and infinities fail its strict comparisons


class _DeviceTables(NamedTuple):
    mics: torch.Tensor
    pairs: torch.Tensor
    incidence: torch.Tensor
    offset: torch.Tensor
    flat_offset: torch.Tensor


def _finite_or_centre(points: torch.Tensor, mic_positions: torch.Tensor) -> torch.Tensor:
    """`points` with non-finite ones replaced by the array centre (their lags are then finite; `mask`
    excludes them from every map)."""
    if not points.numel() or bool(points.abs().max() <= torch.finfo(points.dtype).max):  # max propagates NaN
        return points
    finite = torch.isfinite(points).all(dim=-1, keepdim=True)
    return torch.where(finite, points, mic_positions.mean(0).to(points.dtype))
