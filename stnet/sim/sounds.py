"""Dry signals of interferers: a loudspeaker playing music or speech, or a fan.

Each is synthesised at 16 kHz-class rates from a generator, fills only its windows (with 50 ms fades)
and has, inside them, an RMS of SPEECH_RMS times the window's level in dB (the level a talker has
at 1 m in pyroomacoustics' 1/r convention, so +6 dB is a source twice as loud as a talker).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, sosfilt

from .motion import fade_window
from .scene import Window
from .voice import SPEECH_RMS, procedural_babble

KINDS = ("music", "speech", "fan")


def interferer_signal(kind: str, windows: tuple[Window, ...], n: int, fs: int, rng: np.random.Generator) -> np.ndarray:
    """(n,) float32: `kind` playing inside `windows` (start s, end s, level dB), silent elsewhere."""
    if kind not in KINDS:
        raise ValueError(f"interferer kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    out = np.zeros(n)
    make = {"music": _music, "speech": _speech, "fan": _fan}[kind]
    for start, end, level in windows:
        a, b = round(start * fs), min(round(end * fs), n)
        if b <= a:
            continue
        x = make(b - a, fs, rng)
        x *= SPEECH_RMS * 10 ** (level / 20) / max(float(np.sqrt(np.mean(x**2))), 1e-12)
        ramp = int(0.05 * fs)
        out[a:b] = x * fade_window(b - a, ramp, rising=True) * fade_window(b - a, ramp, rising=False)
    return out.astype(np.float32)


def _music(n: int, fs: int, rng: np.random.Generator) -> np.ndarray:
    """A melody over chords: harmonic notes of a pentatonic scale, 0.2-0.5 s each, and a noise beat."""
    t = np.arange(n) / fs
    out = np.zeros(n)
    scale = 220.0 * 2 ** (np.array([0, 2, 4, 7, 9, 12, 14, 16]) / 12)
    pos = 0
    while pos < n:
        length = min(int(rng.uniform(0.2, 0.5) * fs), n - pos)
        notes = [scale[int(rng.integers(len(scale)))], scale[int(rng.integers(4))] / 2]
        seg = t[:length]
        env = np.exp(-seg / rng.uniform(0.15, 0.4)) * (1 - np.exp(-seg / 0.005))
        for f in notes:
            for k in range(1, 8):
                if k * f < 0.45 * fs:
                    out[pos:pos + length] += env * np.sin(2 * np.pi * k * f * seg + rng.uniform(0, 2 * np.pi)) / k
        pos += length
    beat = sosfilt(butter(2, [2000, min(7000, 0.45 * fs)], btype="band", fs=fs, output="sos"), rng.standard_normal(n))
    out += 0.6 * beat * np.exp(-(t % 0.5) / 0.04)
    return out


def _speech(n: int, fs: int, rng: np.random.Generator) -> np.ndarray:
    """Continuous babble of a procedural voice (a radio or a call on the loudspeaker)."""
    return procedural_babble(fs, float(rng.uniform(100, 220)), rng)(n)


def _fan(n: int, fs: int, rng: np.random.Generator) -> np.ndarray:
    """Broadband fan noise tilted to the low frequencies, with the blade-pass tone and its harmonics."""
    t = np.arange(n) / fs
    noise = sosfilt(butter(1, 800, btype="low", fs=fs, output="sos"), rng.standard_normal(n))
    noise += 0.3 * rng.standard_normal(n)
    blade = rng.uniform(90, 150)
    tone = sum(np.sin(2 * np.pi * k * blade * t + rng.uniform(0, 2 * np.pi)) / k for k in range(1, 6))
    return noise / np.std(noise) + 0.5 * tone
