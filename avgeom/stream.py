"""Streaming: audio in as it arrives, each audio frame's GCC and full-frame map computed once.

`GCCStream` computes each audio frame's GCC once for every camera and tracker, and `StGCFStream` each
audio frame's full-frame map once for the m1 frames it stays in the window.
"""

from __future__ import annotations

from typing import Any

import torch

from ._convert import as_tensor, to_numpy
from .acoustics import AcousticSetup
from .framing import Framing
from .maps import STGCF, AcousticMaps, MapGrid, Selection, _result


class GCCStream:
    """Audio in as it arrives, GCC-PHAT out: each audio frame's GCC is computed once and the last `history`
    are kept, for every camera and tracker reading the stream.

    `push(samples)` takes (M, S) samples (float32 or float64; any S); audio frame a (0-based, framing
    `framing`, the paper's 40 ms / 20 ms by default) becomes available once its last sample arrived. The
    stream keeps the kind, dtype and device of the first samples pushed: numpy samples give numpy GCC.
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
        self.numpy = False  # whether the first samples were numpy (then GCC comes out as numpy)

    def push(self, samples: Any) -> int:
        """Append samples (M, S); returns the number of audio frames completed by them."""
        if self._ring is None and self._pending is None:
            self.numpy = not isinstance(samples, torch.Tensor)
        x = as_tensor(samples, "samples", device=None if self._pending is None else self._pending.device)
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
        slots = (self.count + n_new - keep + torch.arange(keep, device=gcc.device)) % self.history
        self._ring[slots] = gcc.to(self._ring.dtype)
        self.count += n_new
        self._pending = buf[:, n_new * self.framing.hop:]
        return n_new

    def window(self, newest: int, length: int) -> Any:
        """GCC of audio frames newest - length + 1 ... newest, oldest first: (length, P, width)."""
        return self.frames(torch.arange(newest - length + 1, newest + 1))

    def frames(self, indices: Any) -> Any:
        """GCC of the audio frames `indices` (n,), in that order: (n, P, width), in the stream's kind."""
        out = self.gcc_of(indices)
        return to_numpy(out) if self.numpy else out

    def gcc_of(self, indices: Any) -> torch.Tensor:
        """`frames` as a torch tensor on the stream's device, whatever the stream's kind."""
        indices = torch.as_tensor(indices)
        first = max(0, self.count - self.history)
        if self._ring is None or int(indices.min()) < first or int(indices.max()) >= self.count:
            raise ValueError(
                f"indices: audio frames {int(indices.min())} ... {int(indices.max())} are not all in the stream, "
                f"which holds frames {first} ... {self.count - 1} (history {self.history})")
        return self._ring[(indices % self.history).to(self._ring.device)]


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
            maps = self.grid.operator(self.stream.gcc_of(missing), torch.float64).cpu()
            slots = missing % self.m1
            self._maps[slots] = maps
            self._peaks[slots] = maps.flatten(-2).amax(-1)
            self._frame[slots] = missing
        slots_by_t = (newest - torch.arange(self.m1)) % self.m1  # t = 0 (newest) first
        t, k, scores = self.selection.choose(self._peaks[slots_by_t] * self._weights[:, None])
        chosen = self._maps[slots_by_t[t], k] * self._weights[t, None, None]
        out = _result(chosen, self.grid.uv.cpu(), t, k, scores, self.grid.depths, self.selection.depth_rule)
        return to_numpy(out) if self.stream.numpy else out

    def at_video_frame(self, frame: int, fps: float) -> AcousticMaps:
        """stGCF for video frame `frame` at `fps`: the m1 audio frames ending at its timestamp."""
        return self.at_audio_frame(self.stream.framing.audio_frame(frame, fps))
