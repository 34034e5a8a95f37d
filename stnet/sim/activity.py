"""Who speaks when: talk spurts per person, as interval lists, and a turn-taking generator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SpeechActivity:
    """Talk spurts of one person: `intervals` (K, 2) [start, end) seconds, sorted and disjoint."""

    intervals: np.ndarray

    def __post_init__(self) -> None:
        iv = np.asarray(self.intervals, dtype=float).reshape(-1, 2)
        if np.any(iv[:, 1] <= iv[:, 0]) or np.any(iv[1:, 0] < iv[:-1, 1]):
            raise ValueError(f"SpeechActivity.intervals: expected sorted, disjoint [start, end) rows, got {iv}")
        object.__setattr__(self, "intervals", iv)

    def active(self, t: np.ndarray | float) -> np.ndarray:
        """True at times `t` (...) seconds inside a talk spurt."""
        t = np.asarray(t, dtype=float)
        k = np.searchsorted(self.intervals[:, 0], t, side="right") - 1
        inside = k >= 0
        kc = np.clip(k, 0, None)
        return inside & (t < self.intervals[kc, 1]) if len(self.intervals) else np.zeros(t.shape, bool)

    @property
    def total(self) -> float:
        """Seconds of speech."""
        return float(np.sum(self.intervals[:, 1] - self.intervals[:, 0]))


SILENT = SpeechActivity(np.zeros((0, 2)))


def conversation(
    rng: np.random.Generator,
    duration: float,
    speakers: int,
    start: float = 0.3,
    talk: tuple[float, float] = (1.2, 3.5),
    gap: tuple[float, float] = (-0.8, 0.9),
) -> list[SpeechActivity]:
    """Turns of `talk` seconds (uniform range) between `speakers` people, never the same one twice in a
    row when there are several, separated by `gap` seconds (negative: the next speaker starts before the
    previous one stops, an overlap). Returns one activity per speaker, cut at `duration`."""
    spurts: list[list[list[float]]] = [[] for _ in range(speakers)]
    t, who = start, int(rng.integers(speakers))
    while t < duration - 0.3:
        end = min(t + rng.uniform(*talk), duration)
        spurts[who].append([t, end])
        if speakers > 1:
            who = (who + 1 + int(rng.integers(speakers - 1))) % speakers
        t = end + rng.uniform(*gap) if speakers > 1 else end + rng.uniform(max(gap[0], 0.25), max(gap[1], 0.5))
        t = max(t, 0.0)
    return [SpeechActivity(merged(s)) for s in spurts]


def merged(intervals: list[list[float]]) -> np.ndarray:
    """Union of [start, end) intervals, sorted: (K, 2)."""
    out: list[list[float]] = []
    for a, b in sorted(intervals):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return np.asarray(out, dtype=float).reshape(-1, 2)
