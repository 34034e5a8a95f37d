"""Audio/video offset estimation from the data: the shift of the audio that best explains the mouths.

For a candidate offset d, video frame k of a camera is taken to be at ``frame_times(cam)[k] + d`` on
the audio clock; the score of d is the GCF (mean GCC-PHAT over microphone pairs at the mouth's integer
delays) of the analysis window centred there, averaged over annotated frames (the best person per
frame when several are annotated; frames where nobody speaks, by the `speaking` flags, are skipped).
The estimate is the best candidate on a grid of `step_s`, refined by a parabola through its
neighbours. A right offset makes the delays follow a moving speaker; a wrong one compares the audio of
one instant with the mouth of another, so a speaker that moves (or pauses) is what the estimate needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from avgeom.framing import Framing
from avgeom.gcc import gcc_phat
from avgeom.gcf import GCFOperator
from avgeom.tdoa import SPEED_OF_SOUND, lag_table, max_lag_samples

from .media import AudioSource
from .sequence import Sequence

_BLOCK = 256
"""Analysis frames per GCC block, bounding the (frames, pairs, lags) temporaries."""


@dataclass(frozen=True)
class OffsetEstimate:
    """The best offset (seconds), the candidate offsets (S,) and their scores (S,), and the frames used."""

    offset_s: float
    candidates_s: np.ndarray
    score: np.ndarray
    frames_used: int

    @property
    def contrast(self) -> float:
        """Peak score over the median score: about 1 when the data cannot tell the offset."""
        return float(self.score.max() / max(np.median(self.score), 1e-12))


def estimate_av_offset(
    sequence: Sequence,
    cam: str,
    person: str | None = None,
    search_s: tuple[float, float] = (-2.0, 2.0),
    step_s: float = 0.01,
    window_s: float = 0.04,
    max_frames: int = 200,
    c: float = SPEED_OF_SOUND,
) -> OffsetEstimate:
    """The offset d (seconds) to add to `sequence.frame_times(cam)` that maximises the GCF at the mouths.

    `person`: one person id of `sequence.truth(cam)`, or None for all. `search_s`: the range of d;
    `step_s`: its grid (also the analysis hop); `window_s`: the analysis window (Hamming). At most
    `max_frames` annotated frames, evenly spread, are used. Audio is read window by window.
    """
    lo, hi = search_s
    if not (hi > lo and step_s > 0 and window_s > 0):
        raise ValueError(f"search_s, step_s, window_s: expected lo < hi and positive steps, got {search_s}, "
                         f"{step_s}, {window_s}")
    points, usable, times = _annotated_mouths(sequence, cam, person, max_frames)
    audio, mics = sequence.audio, sequence.rig.mics
    framing = Framing.from_seconds(audio.fs, window_s, step_s)
    pairs = mics.pairs
    max_lag = min(max_lag_samples(mics.positions, audio.fs, pairs, c), framing.length - 1)
    lags = lag_table(np.nan_to_num(points), mics.positions, audio.fs, pairs, c, max_lag)
    operator = GCFOperator(lags, 2 * max_lag + 1, encoding="rows")

    shifts = np.arange(math.ceil(lo / step_s - 1e-9), math.floor(hi / step_s + 1e-9) + 1)
    start = np.rint(times * audio.fs).astype(np.int64) - framing.length // 2  # window of frame k at d = 0
    offset = np.rint((start - start.min()) / framing.hop).astype(np.int64)  # its analysis frame, from the first
    first = int(start.min()) + int(shifts[0]) * framing.hop
    gcf = _gcf_track(audio, framing, pairs, max_lag, operator, first, int(offset.max()) + len(shifts))  # (A, K, Q)

    index = offset[:, None] + np.arange(len(shifts))[None, :]  # (K, S): analysis frame of frame k at shift s
    values = gcf[index, np.arange(len(times))[:, None]]  # (K, S, Q)
    values = np.where(usable[:, None, :], values, -np.inf).max(-1)
    score = values.mean(0)
    best = int(np.argmax(score))
    return OffsetEstimate(float((shifts[best] + _parabola(score, best)) * framing.hop / audio.fs),
                          shifts * framing.hop / audio.fs, score, len(times))


def _annotated_mouths(sequence: Sequence, cam: str, person: str | None,
                      max_frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mouths (K, Q, 3), usable (K, Q) and frame times (K,) of up to `max_frames` evenly spread frames
    where at least one chosen person has a known mouth and is not known to be silent."""
    truth = sequence.truth(cam)
    if person is not None and person not in truth:
        raise KeyError(f"person: {person!r} has no ground truth in {sequence.name} {cam} ({', '.join(truth)})")
    chosen = [truth[person]] if person is not None else list(truth.values())
    if not chosen:
        raise ValueError(f"{sequence.name} {cam}: no ground truth to align the audio with")
    points = np.stack([gt.mouth3d for gt in chosen], axis=1)
    usable = np.isfinite(points).all(-1) & np.stack([gt.speaking != 0 for gt in chosen], axis=1)
    frames = np.flatnonzero(usable.any(-1))
    if len(frames) == 0:
        raise ValueError(f"{sequence.name} {cam}: no frame with a known mouth of a (possibly) speaking person")
    frames = frames[np.unique(np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).round().astype(int))]
    return points[frames], usable[frames], sequence.frame_times(cam)[frames]


def _gcf_track(audio: AudioSource, framing: Framing, pairs: torch.Tensor, max_lag: int, operator: GCFOperator,
               first: int, count: int) -> np.ndarray:
    """GCF (count, K, Q) at the operator's points of `count` analysis frames, the first starting at `first`."""
    out = np.empty((count, *operator.shape), dtype=np.float32)
    for a0 in range(0, count, _BLOCK):
        n = min(_BLOCK, count - a0)
        start = first + a0 * framing.hop
        signal = audio.read(start, start + (n - 1) * framing.hop + framing.length)
        out[a0:a0 + n] = operator(gcc_phat(framing.frames(torch.from_numpy(signal)), pairs, max_lag)).numpy()
    return out


def _parabola(score: np.ndarray, i: int) -> float:
    """Sub-grid position (in steps, within +-0.5) of the peak at `i` from a parabola through 3 points."""
    if i == 0 or i == len(score) - 1:
        return 0.0
    a, b, c = score[i - 1], score[i], score[i + 1]
    curvature = a - 2 * b + c
    return float(np.clip(0.5 * (a - c) / curvature, -0.5, 0.5)) if curvature < 0 else 0.0
