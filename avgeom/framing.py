"""Analysis frames of multichannel audio, and which audio frame belongs to which video frame.

Audio frame ``a`` covers the samples ``[a * hop, a * hop + length)`` of the synced signal, multiplied
by a symmetric Hamming window (40 ms every 20 ms by default, the paper's framing). Video frame ``f`` has
the timestamp ``f / fps`` seconds on the same clock. The audio frame that belongs to a video frame is the
last one complete at its timestamp, i.e. the one ending there when the rates allow:

    a(f) = floor((f / fps * fs - length) / hop)

At 16 kHz, 25 fps, 640 / 320 samples this is the paper's ``a = 2 f - 2``: the 40 ms before the frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, overload

import numpy as np
import torch

from ._checks import check_rate
from ._convert import NumpyLike, as_tensor, returns_input_kind

_TIME_TOL = 1e-9
"""Slack when rounding a timestamp to a frame index (25 fps with 16 kHz audio is exact anyway)."""


@dataclass(frozen=True)
class Framing:
    """Frame length and hop in samples at sample rate `fs` (Hz); Hamming-windowed frames.

    ``Framing.from_seconds(16000)`` is the paper's 640-sample frame every 320 samples.
    """

    fs: float
    length: int
    hop: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "fs", check_rate(self.fs, "fs"))
        if not (isinstance(self.length, int) and isinstance(self.hop, int) and self.length >= 2 and self.hop >= 1):
            raise ValueError(f"length, hop: expected integers >= 2 and >= 1 samples, got {self.length!r}, {self.hop!r}")

    @classmethod
    def from_seconds(cls, fs: float, length_s: float = 0.04, hop_s: float = 0.02) -> Framing:
        """Frames of `length_s` seconds every `hop_s` seconds, rounded to whole samples."""
        fs, length_s, hop_s = check_rate(fs, "fs"), check_rate(length_s, "length_s"), check_rate(hop_s, "hop_s")
        return cls(fs, round(length_s * fs), round(hop_s * fs))

    def window(self, dtype: torch.dtype = torch.float32, device: torch.device | None = None) -> torch.Tensor:
        """The symmetric Hamming window, (length,)."""
        return torch.hamming_window(self.length, periodic=False, dtype=dtype, device=device)

    def count(self, num_samples: int) -> int:
        """Number of whole frames in `num_samples` samples (a partial last frame is dropped)."""
        return 0 if num_samples < self.length else 1 + (num_samples - self.length) // self.hop

    @overload
    def frames(self, signal: torch.Tensor) -> torch.Tensor: ...
    @overload
    def frames(self, signal: NumpyLike) -> np.ndarray: ...

    @returns_input_kind
    def frames(self, signal: Any) -> Any:
        """Windowed frames of a signal (channels, samples) -> (T, channels, length), T = `count`.

        Floating input keeps its dtype (float32 audio gives float32 frames); integer PCM becomes float64.
        Raises ValueError on NaN or infinite samples and on signals shorter than one frame.
        """
        x = as_tensor(signal, "signal")
        if x.ndim != 2:
            raise ValueError(f"signal: expected shape (channels, samples), got {tuple(x.shape)}")
        if x.shape[1] < self.length:
            raise ValueError(
                f"signal: {x.shape[1]} samples is shorter than one analysis frame of {self.length} samples "
                f"({self.length / self.fs * 1e3:g} ms at {self.fs:g} Hz)")
        bad = ~torch.isfinite(x)
        if bad.any():
            ch, n = (int(v) for v in bad.nonzero()[0])
            raise ValueError(f"signal: NaN or infinite sample at channel {ch}, sample {n}")
        return x.unfold(1, self.length, self.hop).transpose(0, 1) * self.window(x.dtype)

    def audio_frame(self, video_frame: Any, fps: float) -> Any:
        """The audio frame belonging to video frame(s) `video_frame` at `fps`: the last one that is complete
        at the video frame's timestamp. May be negative for the first video frames (no audio yet)."""
        end = np.asarray(video_frame, dtype=np.float64) * (self.fs / check_rate(fps, "fps"))
        a = np.floor((end - self.length) / self.hop + _TIME_TOL).astype(np.int64)
        return int(a) if a.ndim == 0 else a

    def video_frame(self, audio_frame: Any, fps: float) -> Any:
        """The first video frame at `fps` whose timestamp is at or after the end of audio frame(s)
        `audio_frame`, so the inverse of `audio_frame` on the frames it returns."""
        end = np.asarray(audio_frame, dtype=np.float64) * self.hop + self.length
        f = np.ceil(end * (check_rate(fps, "fps") / self.fs) - _TIME_TOL).astype(np.int64)
        return int(f) if f.ndim == 0 else f


def frame_audio(signal: Any, fs: float, length_s: float = 0.04, hop_s: float = 0.02) -> Any:
    """Hamming-windowed analysis frames: (channels, samples) -> (T, channels, N), N = round(length_s * fs).

    The paper's framing by default (40 ms every 20 ms). numpy in, numpy out; see `Framing.frames`.
    """
    return Framing.from_seconds(fs, length_s, hop_s).frames(signal)
