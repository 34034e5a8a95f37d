"""Test signals and sources: white noise with exact fractional delays per channel (phase ramps), and
random source positions a camera sees inside the AV16.3 room."""

from __future__ import annotations

import numpy as np

from avgeom import load_rig, room_mask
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


def sources_in_view(camera, depths, room, n: int, seed: int, margin: float = 20.0, between: bool = False) -> list:
    """n (pixel (2,), plane index k, world point (3,)): random pixels at least `margin` px inside the
    image, at depth plane k, or midway between planes k and k + 1 with `between`; kept when inside the
    room mask and 0.2 m inside the AV16.3 rig's room (`Rig.room_box`)."""
    rng = np.random.default_rng(seed)
    lo, hi = (np.asarray(b) + s for b, s in zip(load_rig("av16.3").room_box, (0.2, -0.2)))
    out = []
    while len(out) < n:
        uv = rng.uniform([margin, margin], [camera.width - margin, camera.height - margin])
        k = int(rng.integers(0, len(depths) - 1 if between else len(depths)))
        depth = (depths[k] + depths[k + 1]) / 2 if between else depths[k]
        p = camera.backproject(uv, np.float64(depth))
        if room_mask(p, room) and room_mask(p, (lo, hi)):
            out.append((uv, k, p))
    return out
