"""Free-field test signals: white noise with exact fractional delays per channel (phase ramps)."""

from __future__ import annotations

import numpy as np

from avgeom.framing import Framing


def delayed_noise(delays: np.ndarray, length: int, seed: int = 0) -> np.ndarray:
    """(M, length) white noise, channel m delayed by delays[m] samples (circularly, by a phase ramp)."""
    s = np.random.default_rng(seed).standard_normal(length)
    f = np.fft.rfftfreq(length)
    return np.fft.irfft(np.fft.rfft(s) * np.exp(-2j * np.pi * f * np.asarray(delays, dtype=float)[:, None]), n=length)


def delayed_frame(delays: np.ndarray, n: int = 640, seed: int = 0) -> np.ndarray:
    """One Hamming-windowed frame (M, n) cut from the middle of `delayed_noise`."""
    x = delayed_noise(delays, 4096, seed)
    start = (4096 - n) // 2
    return x[:, start: start + n] * np.hamming(n)


def source_frames(point: np.ndarray, mic_positions: np.ndarray, fs: float = 16000.0, n_frames: int = 15,
                  c: float = 340.0, seed: int = 0, snr_db: float | None = None) -> np.ndarray:
    """Paper-framed (T, M, 640) float32 frames of a white-noise source at `point` heard in free field
    (delays |p - m| / c, no attenuation), optionally with independent noise at `snr_db`."""
    framing = Framing.from_seconds(fs)
    length = 1 << int(np.ceil(np.log2(framing.hop * (n_frames + 4))))
    delays = np.linalg.norm(np.asarray(mic_positions) - np.asarray(point), axis=1) / c * fs
    x = delayed_noise(delays - delays.min(), length, seed)
    if snr_db is not None:
        rng = np.random.default_rng(seed + 1)
        x = x + rng.standard_normal(x.shape) * np.sqrt(np.mean(x**2) / 10 ** (snr_db / 10))
    start = framing.hop * 2
    return framing.frames(x[:, start: start + framing.hop * (n_frames + 1)].astype(np.float32))
