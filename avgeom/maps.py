"""Acoustic maps on a camera: the GCF over an image grid at several depth planes, stGCF and vgGCF.

A map samples a pixel grid (ny, nx) at D camera-frame depths: the 3D points (D, ny, nx, 3) are the
back-projections of the grid, and points outside the room box are set to 0 (the reference's mask). The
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

Geometry that does not move (a camera grid and its depths) is precomputed once in a `MapGrid`;
`GCCStream` computes each audio frame's GCC once for every camera and tracker, and `StGCFStream` each
audio frame's full-frame map once for the m1 frames it stays in the window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ._convert import as_tensor, returns_input_kind
from .framing import Framing
from .gcc import gcc_phat
from .gcf import GCFOperator, gcc_columns, lookup_matrix
from .grids import box_grid
from .tdoa import SPEED_OF_SOUND, checked_pairs, max_lag_samples, rounded_path_differences

if TYPE_CHECKING:
    from .camera import Camera
    from .rig import Rig

# --- depth lists ---------------------------------------------------------------------------------------

AV163_DEPTHS: dict[str, dict[str, tuple[float, float]]] = {
    "seq01": {"cam1": (1.5, 0.35), "cam2": (2.75, 0.25), "cam3": (2.3, 0.35)},
    "seq02": {"cam1": (1.5, 0.35), "cam2": (2.75, 0.25), "cam3": (2.3, 0.35)},
    "seq03": {"cam1": (1.5, 0.35), "cam2": (2.75, 0.25), "cam3": (2.3, 0.35)},
    "seq08": {"cam1": (1.5, 0.35), "cam2": (2.5, 0.25), "cam3": (2.1, 0.3)},
    "seq11": {"cam1": (1.5, 0.35), "cam2": (2.5, 0.2), "cam3": (2.0, 0.3)},
    "seq12": {"cam1": (1.5, 0.35), "cam2": (2.5, 0.2), "cam3": (2.0, 0.3)},
    "seq18": {"cam1": (1.5, 0.35), "cam2": (2.5, 0.25), "cam3": (2.0, 0.3)},
    "seq24": {"cam1": (1.5, 0.35), "cam2": (2.5, 0.25), "cam3": (2.0, 0.3)},
    "seq45": {"cam1": (1.5, 0.35), "cam2": (2.5, 0.25), "cam3": (2.0, 0.3)},
}
"""(B, I) per AV16.3 sequence and camera, metres: depth k is B + I k (the reference's Blist / Ilist).
seq25 and seq30 have none in the reference; `av163_depths` gives them seq24's."""


def depth_list(base: float, step: float, count: int = 9) -> torch.Tensor:
    """Depths base + step k, k = 0 ... count - 1: (count,) float64 metres."""
    if not (base > 0 and step > 0 and count >= 1):
        raise ValueError(f"base, step, count: expected > 0, > 0, >= 1, got {base}, {step}, {count}")
    return base + step * torch.arange(count, dtype=torch.float64)


def av163_depths(sequence: str, camera: str, count: int = 9) -> torch.Tensor:
    """The reference's depth list of an AV16.3 sequence ("seq24" or "seq24-2p-0111") and camera."""
    seq = sequence[:5]
    table = AV163_DEPTHS.get("seq24" if seq in ("seq25", "seq30") else seq)
    if table is None or camera not in table:
        raise ValueError(f"sequence, camera: no depth list for {sequence!r}, {camera!r}; known: "
                         f"{', '.join([*AV163_DEPTHS, 'seq25', 'seq30'])} x cam1, cam2, cam3")
    return depth_list(*table[camera], count)


@returns_input_kind
def room_mask(points: Any, room: tuple[Any, Any]) -> torch.Tensor:
    """True for points (..., 3) strictly inside the box room = (lo (3,), hi (3,)) metres."""
    p = as_tensor(points, "points")
    lo, hi = (as_tensor(b, "room", p.dtype) for b in room)
    return ((p > lo) & (p < hi)).all(dim=-1)


# --- the array side ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AcousticSetup:
    """Microphones (M, 3) metres and pairs (P, 2), sample rate `fs` Hz, speed of sound `c` m/s, the room
    box (lo, hi) of valid sources (None: no mask), and `upsample`: GCC lags every 1/upsample sample.

    `max_lag` (samples) is the geometry's bound; GCC frames have ``2 max_lag upsample + 1`` lags at the
    lag rate ``fs upsample``.
    """

    mic_positions: torch.Tensor
    pairs: torch.Tensor
    fs: float
    c: float = SPEED_OF_SOUND
    room: tuple[torch.Tensor, torch.Tensor] | None = None
    upsample: int = 1
    max_lag: int = field(init=False)

    def __post_init__(self) -> None:
        if not (self.fs > 0 and self.c > 0 and math.isfinite(self.fs * self.c)):
            raise ValueError(f"fs, c: expected positive rates in Hz and m/s, got {self.fs!r}, {self.c!r}")
        m = as_tensor(self.mic_positions, "mic_positions", torch.float64)
        object.__setattr__(self, "mic_positions", m)
        object.__setattr__(self, "pairs", checked_pairs(self.pairs, m.shape[0]))
        object.__setattr__(self, "max_lag", max_lag_samples(m, self.pairs, self.fs, self.c))
        if not (isinstance(self.upsample, int) and self.upsample >= 1):
            raise ValueError(f"upsample: expected an integer >= 1, got {self.upsample!r}")

    @classmethod
    def from_rig(cls, rig: Rig, c: float = SPEED_OF_SOUND, upsample: int = 1) -> AcousticSetup:
        """The microphones, pairs, sample rate and room of a `Rig`."""
        return cls(rig.mics.positions, rig.mics.pairs, float(rig.fs), c, rig.room, upsample)

    @property
    def lag_rate(self) -> float:
        """Rate of the GCC lag axis, Hz."""
        return self.fs * self.upsample

    @property
    def width(self) -> int:
        """Lags per GCC row."""
        return 2 * self.max_lag * self.upsample + 1

    def gcc(self, frames: Any) -> torch.Tensor:
        """GCC-PHAT of windowed frames (T, M, N) for this setup: (T, P, width)."""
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

    def lag_index(self, points: torch.Tensor, flat: bool = False) -> torch.Tensor:
        """GCC lag-axis indices (..., P) int64 of world points (..., 3) at this setup's lag rate; with
        `flat`, positions in one GCC frame flattened to (P width,): index + p width for pair p."""
        points = _finite_or_centre(points, self.mic_positions)
        offset = torch.full((self.pairs.shape[0],), float(self.max_lag * self.upsample), dtype=torch.float64)
        if flat:
            offset += torch.arange(self.pairs.shape[0]) * self.width
        return rounded_path_differences(points.to(torch.float64), self.mic_positions, self.pairs,
                                        self.lag_rate / self.c, offset)

    def mask(self, points: torch.Tensor) -> torch.Tensor:
        """True for points (..., 3) that are finite and inside the room box (if the setup has one). Points
        a camera cannot image (NaN from `Camera.depth_planes`, e.g. off-image corners of a search crop at
        the image border) are masked: their GCF is 0, like points outside the room."""
        finite = torch.isfinite(points).all(dim=-1)
        return finite if self.room is None else finite & room_mask(points, self.room)  # NaN fails room_mask too


def _finite_or_centre(points: torch.Tensor, mic_positions: torch.Tensor) -> torch.Tensor:
    """`points` with non-finite ones replaced by the array centre (their lags are then finite; `mask`
    excludes them from every map)."""
    finite = torch.isfinite(points).all(dim=-1, keepdim=True)
    if bool(finite.all()):
        return points
    return torch.where(finite, points, mic_positions.mean(0).to(points.dtype))


# --- selection -----------------------------------------------------------------------------------------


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

    def weights(self, m1: int) -> torch.Tensor:
        """Penalty factors (m1,) for t = 0 (newest) ... m1 - 1; they must stay positive."""
        w = 1 - self.penalty * torch.arange(m1, dtype=torch.float64)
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
class AcousticMaps:
    """Chosen maps (m2, ny, nx) (penalised GCF, [row = y, col = x]) with their frame t (frames back from the
    newest), depth index k and penalised guidance score (m2,), descending; the pixel (u, v) of the highest
    peak, and D_kmax as a depth index and in metres."""

    maps: torch.Tensor
    t: torch.Tensor
    k: torch.Tensor
    scores: torch.Tensor
    peak_uv: torch.Tensor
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
    """A pixel grid (ny, nx, 2) of a camera at depths (D,), precomputed: 3D points (D, ny, nx, 3), room
    mask (D, ny, nx), lag table and its `GCFOperator`. Calling it on GCC frames (T, P, width) gives the
    maps (T, D, ny, nx), masked points 0."""

    def __init__(self, camera: Camera, uv: Any, depths: Any, setup: AcousticSetup) -> None:
        self.uv = as_tensor(uv, "uv", torch.float64)
        if self.uv.ndim != 3 or self.uv.shape[-1] != 2:
            raise ValueError(f"uv: expected a pixel grid (ny, nx, 2), got {tuple(self.uv.shape)}")
        self.depths = as_tensor(depths, "depths", torch.float64)
        self.setup = setup
        self.points = camera.depth_planes(self.uv, self.depths)
        self.mask = setup.mask(self.points)
        self.operator = GCFOperator(setup.lag_index(self.points), setup.width, self.mask)

    @property
    def lag_rate(self) -> float:
        return self.setup.lag_rate

    def __call__(self, gcc: Any) -> torch.Tensor:
        return self.operator(gcc)


def stgcf(gcc: Any, grid: MapGrid, selection: Selection = STGCF) -> AcousticMaps:
    """stGCF of the GCC of the last m1 audio frames (m1, P, width), oldest first, over a `MapGrid`."""
    g = as_tensor(gcc, "gcc")
    maps = grid.operator(g, torch.float64)  # (m1, D, ny, nx), oldest first
    w = selection.weights(g.shape[0]).flip(0)
    penalised = maps * w[:, None, None, None]
    t, k, scores = selection.choose(penalised.flatten(-2).amax(-1).flip(0))
    chosen = penalised[g.shape[0] - 1 - t, k]
    return _result(chosen, grid.uv, t, k, scores, grid.depths, selection.depth_rule)


# --- moving boxes: vgGCF --------------------------------------------------------------------------------


def vggcf(
    gcc: Any,
    camera: Camera,
    setup: AcousticSetup,
    depths: Any,
    face_box: Any,
    search_box: Any,
    selection: Selection = VGGCF,
    step: float = 3.0,
) -> AcousticMaps:
    """vgGCF of the GCC of the last m1 audio frames (m1, P, width), oldest first.

    The face box (x, y, w, h) pixels chooses the (t, k) on its grid at `depths`; the maps are then
    evaluated at those (t, k) over the search box's grid (a 120 x 120 box gives (m2, 40, 40)). Without a
    face (`face_box` None) the search box guides itself: stGCF over the search image (the paper's fallback).
    """
    g = as_tensor(gcc, "gcc")
    setup.check_gcc(g)
    d = as_tensor(depths, "depths", torch.float64)
    search_uv = box_grid(*_box(search_box, "search_box"), step)
    guide_uv = search_uv if face_box is None else box_grid(*_box(face_box, "face_box"), step)
    n_guide = guide_uv.shape[0] * guide_uv.shape[1]
    uv = torch.cat([guide_uv.reshape(-1, 2), search_uv.reshape(-1, 2)])
    points = camera.depth_planes(uv, d)  # (D, guide + search, 3)
    guide, search = points[:, :n_guide], points[:, n_guide:]
    n_frames, n_pairs = g.shape[:2]
    columns = gcc_columns(g)  # (P width, m1), oldest first
    w = selection.weights(n_frames)  # t = 0 (newest) first
    sums = lookup_matrix(setup.lag_index(guide, flat=True).reshape(-1, n_pairs), columns.shape[0]) @ columns
    guide_maps = sums.T.reshape(n_frames, *guide.shape[:2]).flip(0) * (w / n_pairs)[:, None, None]
    guide_maps = guide_maps * setup.mask(guide)
    t, k, scores = selection.choose(guide_maps.amax(dim=-1))
    # stage 2 at the chosen (t, k): one look-up table per distinct depth, read for all its frames at once
    maps = torch.empty(len(t), search.shape[1], dtype=torch.float64)
    depths_used, which = torch.unique(k, return_inverse=True)
    for j, flat in enumerate(setup.lag_index(search[depths_used], flat=True)):
        i = torch.nonzero(which == j)[:, 0]
        maps[i] = (lookup_matrix(flat, columns.shape[0]) @ columns[:, n_frames - 1 - t[i]]).T
    maps = maps * (w[t] / n_pairs)[:, None]
    maps = maps * setup.mask(search[k])
    maps = maps.reshape(-1, *search_uv.shape[:2])
    return _result(maps, search_uv, t, k, scores, d, selection.depth_rule)


def _box(box: Any, name: str) -> tuple[float, float, float, float]:
    values = np.asarray(box, dtype=np.float64).reshape(-1)
    if values.shape != (4,) or not np.isfinite(values).all() or values[2] <= 0 or values[3] <= 0:
        raise ValueError(f"{name}: expected (x, y, w, h) pixels with w, h > 0, got {box!r}")
    return tuple(float(v) for v in values)  # type: ignore[return-value]


# --- streaming -----------------------------------------------------------------------------------------


class GCCStream:
    """Audio in as it arrives, GCC-PHAT out: each audio frame's GCC is computed once and the last `history`
    are kept, for every camera and tracker reading the stream.

    `push(samples)` takes (M, S) samples (float32 or float64; any S); audio frame a (0-based, framing
    `framing`, the paper's 40 ms / 20 ms by default) becomes available once its last sample arrived.
    """

    def __init__(self, setup: AcousticSetup, framing: Framing | None = None, history: int = 15) -> None:
        if history < 1:
            raise ValueError(f"history: expected at least 1 frame, got {history}")
        self.setup = setup
        self.framing = framing or Framing.from_seconds(setup.fs)
        if abs(self.framing.fs - setup.fs) > 1e-9 * setup.fs:
            raise ValueError(f"framing: built for {self.framing.fs:g} Hz, the setup is at {setup.fs:g} Hz")
        self.history = history
        self.count = 0  # audio frames completed so far
        self._pending: torch.Tensor | None = None  # samples not yet consumed by a complete frame
        self._ring: torch.Tensor | None = None  # (history, P, width); frame a in slot a % history

    def push(self, samples: Any) -> int:
        """Append samples (M, S); returns the number of audio frames completed by them."""
        x = as_tensor(samples, "samples")
        n_mics = self.setup.mic_positions.shape[0]
        if x.ndim != 2 or x.shape[0] != n_mics:
            raise ValueError(f"samples: expected shape ({n_mics}, S), one channel per microphone, got {tuple(x.shape)}")
        if not torch.isfinite(x).all():
            raise ValueError("samples: contains NaN or infinite values")
        buf = x if self._pending is None else torch.cat([self._pending.to(x.dtype), x], dim=1)
        n_new = self.framing.count(buf.shape[1])
        if n_new == 0:
            self._pending = buf
            return 0
        keep = min(n_new, self.history)  # older frames would be evicted before anyone could read them
        first = (n_new - keep) * self.framing.hop
        gcc = self.setup.gcc(self.framing.frames(buf[:, first:]))
        if self._ring is None:  # its dtype is that of the first samples pushed
            self._ring = gcc.new_zeros((self.history, *gcc.shape[1:]))
        slots = (self.count + n_new - keep + torch.arange(keep)) % self.history
        self._ring[slots] = gcc.to(self._ring.dtype)
        self.count += n_new
        self._pending = buf[:, n_new * self.framing.hop:]
        return n_new

    def window(self, newest: int, length: int) -> torch.Tensor:
        """GCC of audio frames newest - length + 1 ... newest, oldest first: (length, P, width)."""
        return self.frames(torch.arange(newest - length + 1, newest + 1))

    def frames(self, indices: torch.Tensor) -> torch.Tensor:
        """GCC of the audio frames `indices` (n,), in that order: (n, P, width)."""
        first = max(0, self.count - self.history)
        if self._ring is None or int(indices.min()) < first or int(indices.max()) >= self.count:
            raise ValueError(
                f"indices: audio frames {int(indices.min())} ... {int(indices.max())} are not all in the stream, "
                f"which holds frames {first} ... {self.count - 1} (history {self.history})")
        return self._ring[indices % self.history]


class StGCFStream:
    """Full-frame stGCF over a `GCCStream` for one `MapGrid`: each audio frame's map is computed once and
    kept for the m1 frames of the window, so consecutive video frames share work (two new maps per video
    frame at 25 fps with 20 ms hops)."""

    def __init__(self, stream: GCCStream, grid: MapGrid, m1: int = 15, selection: Selection = STGCF) -> None:
        if abs(grid.lag_rate - stream.setup.lag_rate) > 1e-9 * grid.lag_rate:
            raise ValueError(f"grid: its lag table is for a {grid.lag_rate:g} Hz lag rate, the stream's GCC is at "
                             f"{stream.setup.lag_rate:g} Hz; build the grid with the stream's setup")
        if grid.operator.width != stream.setup.width:
            raise ValueError(f"grid: reads {grid.operator.width} lags, the stream keeps {stream.setup.width}")
        if not 1 <= m1 <= stream.history:
            raise ValueError(f"m1: expected 1 ... {stream.history} (the stream's history), got {m1}")
        self.stream, self.grid, self.m1, self.selection = stream, grid, m1, selection
        self._weights = selection.weights(m1)
        self._maps = torch.zeros(m1, *grid.operator.shape, dtype=torch.float64)  # frame a in slot a % m1
        self._peaks = torch.zeros(m1, grid.operator.shape[0], dtype=torch.float64)
        self._frame = torch.full((m1,), -1, dtype=torch.int64)  # which audio frame each slot holds

    def at_audio_frame(self, newest: int) -> AcousticMaps:
        """stGCF of audio frames newest - m1 + 1 ... newest."""
        frames = torch.arange(newest - self.m1 + 1, newest + 1)
        missing = frames[self._frame[frames % self.m1] != frames]
        if missing.numel():
            maps = self.grid.operator(self.stream.frames(missing), torch.float64)
            slots = missing % self.m1
            self._maps[slots] = maps
            self._peaks[slots] = maps.flatten(-2).amax(-1)
            self._frame[slots] = missing
        slots_by_t = (newest - torch.arange(self.m1)) % self.m1  # t = 0 (newest) first
        t, k, scores = self.selection.choose(self._peaks[slots_by_t] * self._weights[:, None])
        chosen = self._maps[slots_by_t[t], k] * self._weights[t, None, None]
        return _result(chosen, self.grid.uv, t, k, scores, self.grid.depths, self.selection.depth_rule)

    def at_video_frame(self, frame: int, fps: float) -> AcousticMaps:
        """stGCF for video frame `frame` at `fps`: the m1 audio frames ending at its timestamp."""
        return self.at_audio_frame(self.stream.framing.audio_frame(frame, fps))
