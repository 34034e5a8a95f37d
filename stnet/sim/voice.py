"""Dry speech for each person: a procedural voice (default, needs nothing installed), espeak-ng when it
is installed, or recordings a user gives. Every voice fills exactly the person's talk spurts and is
silent elsewhere; speech is scaled to an RMS of `SPEECH_RMS` over the spurts."""

from __future__ import annotations

import io
import shutil
import subprocess
from math import gcd
from pathlib import Path

import numpy as np
import soundfile as sf
from scipy.signal import butter, resample_poly, sosfilt

from .activity import SpeechActivity
from .motion import fade_window

SPEECH_RMS = 0.1
"""RMS of the dry speech over its talk spurts (the level at 1 m in pyroomacoustics' 1/r convention)."""

VOWELS = {"a": (730, 1090, 2440), "e": (530, 1840, 2480), "i": (270, 2290, 3010), "o": (570, 840, 2410),
          "u": (300, 870, 2240), "@": (500, 1500, 2500), "ae": (660, 1720, 2410)}
"""Formants F1-F3 (Hz) of adult male vowels (Peterson and Barney); F4 is 3500 Hz. Scaled up for higher voices."""

BANDWIDTHS = (80.0, 100.0, 150.0, 220.0)
"""Formant bandwidths (Hz)."""


def speech(activity: SpeechActivity, duration: float, fs: int, f0: float, rng: np.random.Generator,
           voice: str = "procedural") -> np.ndarray:
    """Dry speech (N,) float32, N = round(duration * fs), for one person's talk spurts.

    `voice`: "procedural", "espeak" (espeak-ng must be on the PATH), or the path of a wav file of real
    speech (resampled to `fs`; consecutive spurts take consecutive stretches of it from a random start).
    `f0` (Hz) sets the procedural and espeak voices' pitch.
    """
    n = round(duration * fs)
    out = np.zeros(n, dtype=np.float64)
    if voice == "procedural":
        fill = procedural_babble(fs, f0, rng)
    elif voice == "espeak":
        fill = _espeak_filler(fs, f0, rng)
    else:
        fill = _recording_filler(Path(voice), fs, rng)
    for start, end in activity.intervals:
        a, b = round(start * fs), min(round(end * fs), n)
        if b > a:
            out[a:b] = _faded(fill(b - a))
    active = activity.active(np.arange(n) / fs)
    if active.any():
        out *= SPEECH_RMS / max(np.sqrt(np.mean(out[active] ** 2)), 1e-12)
    return out.astype(np.float32)


def mouth_opening(signal: np.ndarray, fs: int, times: np.ndarray, window: float = 0.04) -> np.ndarray:
    """How far the mouth is open at `times` (T,) seconds, in [0, 1], from the dry speech's RMS over
    `window` seconds (0.5 at the speech's mean level)."""
    half = int(window * fs / 2)
    power = np.concatenate([[0.0], np.cumsum(signal.astype(np.float64) ** 2)])
    centre = np.clip(np.rint(np.asarray(times) * fs).astype(int), 0, len(signal))
    lo, hi = np.clip(centre - half, 0, len(signal)), np.clip(centre + half, 0, len(signal))
    rms = np.sqrt((power[hi] - power[lo]) / np.maximum(hi - lo, 1))
    return np.clip(0.5 * rms / SPEECH_RMS, 0.0, 1.0)


def resample(x: np.ndarray, fs_in: int, fs_out: int) -> np.ndarray:
    """Band-limited resampling of (N,) from `fs_in` to `fs_out` Hz (polyphase)."""
    if fs_in == fs_out:
        return x
    g = gcd(int(fs_in), int(fs_out))
    return resample_poly(x, fs_out // g, fs_in // g)


def _faded(x: np.ndarray, fade: int = 160) -> np.ndarray:
    """`x` with raised-cosine fade-in and fade-out of `fade` samples (no clicks at spurt edges)."""
    k = min(fade, len(x) // 2)
    return x * fade_window(len(x), k, rising=True) * fade_window(len(x), k, rising=False) if k else x


# --- procedural voice ---------------------------------------------------------------------------------------


def procedural_babble(fs: int, f0: float, rng: np.random.Generator):
    """A function n -> n samples of babble from a source-filter voice with pitch `f0`."""
    scale = (f0 / 120.0) ** 0.35  # formants of higher voices (shorter vocal tracts) are higher

    def fill(n: int) -> np.ndarray:
        out = np.zeros(n)
        t = int(rng.uniform(0.0, 0.05) * fs)
        while t < n - int(0.08 * fs):
            for _ in range(int(rng.integers(1, 5))):  # a word of 1-4 syllables
                seg = _syllable(rng, fs, f0 * (1.1 - 0.25 * t / n), scale)[:max(n - t, 0)]
                out[t:t + len(seg)] += seg
                t += len(seg)
            t += int(fs * (rng.uniform(0.2, 0.35) if rng.random() < 0.15 else rng.uniform(0.03, 0.15)))
        return out

    return fill


def _syllable(rng: np.random.Generator, fs: int, f0: float, scale: float) -> np.ndarray:
    """An optional consonant (fricative, plosive or nasal) then a vowel, as one signal."""
    parts = []
    kind = rng.choice(["none", "fricative", "plosive", "nasal"], p=[0.2, 0.35, 0.3, 0.15])
    if kind == "fricative":
        band = [(2500, 6500), (1800, 4500), (1200, 6000)][int(rng.integers(3))]
        parts.append(0.35 * _noise_burst(rng, fs, rng.uniform(0.05, 0.11), band))
    elif kind == "plosive":
        parts += [np.zeros(int(0.015 * fs)), 0.6 * _noise_burst(rng, fs, 0.012, (1000, 7000))]
    elif kind == "nasal":
        parts.append(0.4 * _voiced(rng, fs, rng.uniform(0.04, 0.07), f0, (250, 2000, 2700), scale))
    vowel = list(VOWELS.values())[int(rng.integers(len(VOWELS)))]
    stress = 1.0 + 0.12 * (rng.random() < 0.3)
    parts.append(_voiced(rng, fs, rng.uniform(0.09, 0.22), f0 * stress, vowel, scale))
    return np.concatenate(parts)


def _voiced(rng: np.random.Generator, fs: int, seconds: float, f0: float, formants: tuple, scale: float) -> np.ndarray:
    """A glottal source through four formant resonators, with a 15 ms attack and a 25 ms decay.

    The source is the derivative of a Rosenberg-C pulse train (opening 40 %, abrupt closing 16 % of each
    period: the closure excites all frequencies, as in real voices), with 1.5 % jitter and 8 % shimmer
    per period, a slow pitch glide, and breath noise, strongest in the open phase. The breath fills the
    valleys between harmonics as in real (slightly breathy) voices; without it GCC-PHAT, which weighs
    every frequency alike, finds the delay in only about half of the 40 ms frames.
    """
    n = int(seconds * fs)
    t = np.arange(n) / fs
    glide = 1 + rng.uniform(-0.06, 0.06) * t / max(seconds, 1e-9)
    periods = int(seconds * f0 * 1.2) + 2
    jitter = np.interp(t * f0, np.arange(periods), 0.015 * rng.standard_normal(periods))
    phase = np.cumsum(f0 * glide * (1 + jitter) / fs)
    cycle, p = phase.astype(int), phase % 1.0
    flow = np.where(p < 0.4, 0.5 - 0.5 * np.cos(np.pi * p / 0.4),
                    np.where(p < 0.56, np.cos(0.5 * np.pi * (p - 0.4) / 0.16), 0.0))
    shimmer = 1 + 0.08 * rng.standard_normal(cycle.max() + 1)
    noise = sosfilt(butter(1, 200, btype="high", fs=fs, output="sos"), rng.standard_normal(n))
    breath = np.where(p < 0.56, 4.0, 0.8) * (f0 / fs) * noise  # ~ the pulse derivative's peak of pi f0 / (0.8 fs)
    source = np.diff(flow * shimmer[cycle], prepend=0.0) + breath
    freqs = [f * scale for f in formants] + [3500.0 * scale]
    y = sosfilt(_resonators(freqs, fs), source)
    return y * _envelope(n, int(0.015 * fs), int(0.025 * fs)) * 8.0


def _noise_burst(rng: np.random.Generator, fs: int, seconds: float, band: tuple[float, float]) -> np.ndarray:
    n = max(int(seconds * fs), 8)
    hi = min(band[1], 0.45 * fs)
    y = sosfilt(butter(2, [band[0], hi], btype="band", fs=fs, output="sos"), rng.standard_normal(n))
    return y * _envelope(n, n // 4, n // 3) * 0.3


def _resonators(freqs: list[float], fs: int) -> np.ndarray:
    """Second-order sections of resonators at `freqs` (Hz) with BANDWIDTHS, each of unit gain at 0 Hz."""
    sos = []
    for f, bw in zip(freqs, BANDWIDTHS):
        r = np.exp(-np.pi * bw / fs)
        a1, a2 = -2 * r * np.cos(2 * np.pi * min(f, 0.45 * fs) / fs), r * r
        sos.append([1 + a1 + a2, 0.0, 0.0, 1.0, a1, a2])
    return np.array(sos)


def _envelope(n: int, attack: int, decay: int) -> np.ndarray:
    env = np.ones(n)
    attack, decay = min(attack, n // 2), min(decay, n // 2)
    if attack:
        env[:attack] = np.sin(0.5 * np.pi * np.arange(attack) / attack) ** 2
    if decay:
        env[n - decay:] = np.cos(0.5 * np.pi * np.arange(1, decay + 1) / decay) ** 2
    return env


# --- espeak-ng and recordings -------------------------------------------------------------------------------

WORDS = (  # the espeak voice's sentences are random strings of these
    "the", "meeting", "starts", "at", "nine", "we", "have", "three", "items", "on", "list", "first", "budget",
    "then", "new", "room", "plan", "and", "last", "schedule", "for", "next", "week", "can", "you", "see", "screen",
    "I", "think", "numbers", "look", "good", "but", "should", "check", "them", "again", "please", "send", "me",
    "file", "after", "lunch", "who", "will", "present", "report", "today", "yes", "that", "works", "let", "us",
    "move", "to", "point", "thank", "everyone",
)


def _espeak_filler(fs: int, f0: float, rng: np.random.Generator):
    """A function n -> n samples of espeak-ng speech: random sentences, joined by short pauses."""
    exe = shutil.which("espeak-ng")
    if exe is None:
        raise RuntimeError("voice 'espeak': espeak-ng is not installed (apt-get install espeak-ng), "
                           "use voice='procedural' or a wav file")
    variant = ("f2", "f3", "f4")[int(rng.integers(3))] if f0 > 160 else ("m1", "m3", "m7")[int(rng.integers(3))]
    pitch = int(np.clip(50 + (f0 - (200 if f0 > 160 else 115)) * 0.8, 10, 90))

    def fill(n: int) -> np.ndarray:
        pieces, total = [], 0
        while total < n:
            text = " ".join(rng.choice(WORDS, size=int(rng.integers(4, 10))))
            speed = str(int(rng.integers(150, 185)))
            run = subprocess.run([exe, "-v", f"en-us+{variant}", "-p", str(pitch), "-s", speed, "--stdout", text],
                                 capture_output=True, check=True)
            data, rate = sf.read(io.BytesIO(run.stdout), dtype="float64")
            pieces += [_trimmed(resample(data, rate, fs)), np.zeros(int(rng.uniform(0.08, 0.25) * fs))]
            total += len(pieces[-2]) + len(pieces[-1])
        return np.concatenate(pieces)[:n]

    return fill


def _recording_filler(path: Path, fs: int, rng: np.random.Generator):
    """A function n -> the next n samples of the recording at `path`, looping, from a random start."""
    try:
        data, rate = sf.read(str(path), dtype="float64", always_2d=True)
    except (RuntimeError, sf.LibsndfileError) as exc:
        raise ValueError(f"voice: {path} is not a readable sound file ({exc})") from None
    x = resample(data.mean(axis=1), rate, fs)
    x = x - x.mean()
    if len(x) < fs // 10 or not np.any(x):
        raise ValueError(f"voice: {path} holds no usable speech (under 0.1 s or silent)")
    position = [int(rng.integers(len(x)))]

    def fill(n: int) -> np.ndarray:
        idx = (position[0] + np.arange(n)) % len(x)
        position[0] = int(idx[-1] + 1)
        return x[idx]

    return fill


def _trimmed(x: np.ndarray, threshold: float = 0.01) -> np.ndarray:
    """`x` without leading and trailing near-silence (below `threshold` of its peak)."""
    loud = np.flatnonzero(np.abs(x) > threshold * max(np.abs(x).max(), 1e-12))
    return x[loud[0]:loud[-1] + 1] if len(loud) else x[:0]
