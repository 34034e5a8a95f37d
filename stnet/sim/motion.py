"""Smooth functions of time for trajectories, postures, head turns, light levels and fades."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.signal import fftconvolve


@dataclass(frozen=True)
class Trajectory:
    """A smooth function of time t (seconds) -> (D,) through keyframes, plus an optional sway.

    Between keyframes it is a monotone cubic (PCHIP): C1, and it never overshoots the keyframe values,
    so a path between two points inside the room stays inside it. Before the first and after the last
    keyframe it holds the end value. The sway adds sum_k amp[k] sin(2 pi freq[k] t + phase[k]) (K, D).
    """

    times: np.ndarray  # (K,) increasing seconds
    values: np.ndarray  # (K, D)
    sway_amp: np.ndarray = field(default_factory=lambda: np.zeros((0, 1)))  # (S, D)
    sway_freq: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (S,) Hz
    sway_phase: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (S,) radians

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float).reshape(-1)
        values = np.asarray(self.values, dtype=float).reshape(len(times), -1)
        if len(times) == 0 or np.any(np.diff(times) <= 0):
            raise ValueError(f"Trajectory.times: expected at least one strictly increasing time, got {times}")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)

    @property
    def dim(self) -> int:
        return self.values.shape[1]

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        """Values at times `t` (...) seconds -> (..., D)."""
        t = np.asarray(t, dtype=float)
        out = self._keyframed(t)
        if len(self.sway_freq):
            arg = 2 * np.pi * t[..., None] * self.sway_freq + self.sway_phase  # (..., S)
            out = out + np.sin(arg) @ self.sway_amp
        return out

    def velocity(self, t: np.ndarray | float) -> np.ndarray:
        """Time derivative of the keyframed part at `t` (...) -> (..., D) per second (sway excluded)."""
        t = np.asarray(t, dtype=float)
        if len(self.times) == 1:
            return np.zeros((*t.shape, self.dim))
        inside = (t > self.times[0]) & (t < self.times[-1])
        v = self._derivative(np.clip(t, self.times[0], self.times[-1]))
        return np.where(inside[..., None], v, 0.0)

    def _keyframed(self, t: np.ndarray) -> np.ndarray:
        if len(self.times) == 1:
            return np.broadcast_to(self.values[0], (*t.shape, self.dim)).copy()
        return self._spline(np.clip(t, self.times[0], self.times[-1]))

    @functools.cached_property
    def _spline(self) -> PchipInterpolator:
        return PchipInterpolator(self.times, self.values, axis=0)

    @functools.cached_property
    def _derivative(self) -> PchipInterpolator:
        return self._spline.derivative()


def constant(value: float | np.ndarray) -> Trajectory:
    """A track that holds `value` forever."""
    return Trajectory(np.zeros(1), np.atleast_1d(np.asarray(value, dtype=float))[None])


def with_sway(track: Trajectory, rng: np.random.Generator, amplitude: float | np.ndarray,
              freqs: tuple = (0.13, 0.31)) -> Trajectory:
    """`track` plus a slow sway of about `amplitude` (scalar or (D,)) with random phases and amplitudes."""
    amp = np.broadcast_to(np.asarray(amplitude, dtype=float), (track.dim,))
    n = len(freqs)
    f = np.asarray(freqs, dtype=float) * rng.uniform(0.8, 1.25, n)
    a = amp * rng.uniform(0.5, 1.0, (n, track.dim)) / np.sqrt(n)
    return Trajectory(track.times, track.values, a, f, rng.uniform(0, 2 * np.pi, n))


def smoothstep(x: np.ndarray | float) -> np.ndarray:
    """0 below 0, 1 above 1, 3x^2 - 2x^3 between."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    return x * x * (3 - 2 * x)


def fade_window(length: int, ramp: int, rising: bool) -> np.ndarray:
    """(length,) window of ones with a raised-cosine ramp over its first (`rising`) or last `ramp` samples."""
    w = np.ones(length)
    ramp = min(ramp, length)
    if ramp:
        r = 0.5 - 0.5 * np.cos(np.pi * (np.arange(ramp) + 0.5) / ramp)
        if rising:
            w[:ramp] = r
        else:
            w[length - ramp:] = r[::-1]
    return w


def fade_edges(steps: np.ndarray, ramp: int) -> np.ndarray:
    """A sequence of 0/1 steps (N,) with each step smoothed over `ramp` samples (a Hann-window mean)."""
    if ramp < 2:
        return np.asarray(steps, dtype=float)
    window = np.hanning(ramp + 2)[1:-1]
    return np.clip(fftconvolve(np.asarray(steps, dtype=float), window / window.sum(), mode="same"), 0.0, 1.0)
