"""Calibrating a set of weights' thresholds on validation scenes: θ1, θ2 (template update / reset on the
quality q) and θv (the visual observation's score), kept in the checkpoint (`stnet calibrate`).

The QAM is trained towards 2 / (exp(0.05 e) + 1) of the position error e, so the paper's θ2 = 0.94 reads
"reset when the network predicts more than 2.4 px of error"; what q a given set of weights actually
outputs, and how well it ranks the errors, is measured here. The tracker runs on validation views with
the template rule off (so every frame is judged by the same weights), and each (frame, speaker) with
ground truth gives q, the tracker's error e px, the visual peak's score max F^v and that peak's error:

- θ2: the largest q such that, among the frames at or below it, at least `lost_share` are lost (error
  beyond half the face-box diagonal, the ACC rule); if no q qualifies, half the smallest q seen (the
  rule never resets on these scenes);
- θ1: the smallest q such that, among the frames at or above it, at least `good_share` are within
  `good_px`; if none qualifies, 1 (never update);
- θv: the largest score such that, among the peaks at or below it, at least `lost_share` miss the face
  (the same rule); if none qualifies, the smallest score seen (every peak is kept).

A tail counts only with at least `min_count` frames. Tune on training or validation scenes, never test.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .data import Sequence
from .evaluate import estimates, ground_truth
from .model import STNet, Thresholds, save_checkpoint
from .tracker import StreamingTracker, TrackerConfig, track_sequence


class Calibration(NamedTuple):
    """Calibrated thresholds and what they were measured on (counts of (frame, speaker) instances)."""

    theta1: float
    theta2: float
    theta_v: float
    instances: int
    lost_share: float
    """The share of instances whose tracker error is beyond half the face-box diagonal."""
    views: list[str]

    @property
    def thresholds(self) -> Thresholds:
        return Thresholds(self.theta1, self.theta2)


def lower_tail_threshold(values: np.ndarray, bad: np.ndarray, share: float, min_count: int) -> float | None:
    """The largest v in `values` such that at least `share` of the entries with value <= v are `bad`, over
    at least `min_count` entries; None when none qualifies."""
    order = np.argsort(values, kind="stable")
    v, b = values[order], bad[order].astype(float)
    rate = np.cumsum(b) / np.arange(1, len(b) + 1)
    ok = (rate >= share) & (np.arange(1, len(b) + 1) >= min_count)
    ok &= np.append(v[1:] != v[:-1], True)  # only at the last of equal values
    return float(v[ok][-1]) if ok.any() else None


def calibrate(model: STNet, sequences: Iterable[Sequence], cameras: list[str] | None = None,
              config: TrackerConfig | None = None, *, good_px: float = 4.0, good_share: float = 0.95,
              lost_share: float = 0.5, min_count: int = 20, progress: bool = True) -> Calibration:
    """θ1, θ2 and θv of `model` measured on every view of `sequences` (see the module docstring);
    `config`: the tracker's other switches (its template rule is switched off)."""
    if not (good_px > 0 and 0 < good_share <= 1 and 0 < lost_share <= 1 and min_count >= 1):
        raise ValueError(f"good_px > 0, good_share and lost_share in (0, 1], min_count >= 1 expected; got "
                         f"{good_px}, {good_share}, {lost_share}, {min_count}")
    config = dataclasses.replace(config or TrackerConfig.for_model(model), update_reset="off")
    q, err, half, score, peak_err, views = [], [], [], [], [], []
    for seq in sequences:
        for cam in cameras or seq.cameras:
            truth = ground_truth(seq, cam)
            peaks: dict[int, dict[str, tuple[float, tuple[float, float]]]] = {}

            def keep(frame: int, tracker: StreamingTracker, peaks: dict = peaks) -> None:
                peaks[frame] = dict(tracker.last_peaks)

            tracks = track_sequence(model, seq, cam, config=config, progress=progress, on_frame=keep)
            uv, _ = estimates(tracks, truth.persons, len(truth.uv))
            quality = np.full(uv.shape[:2], np.nan)
            for tr in tracks:
                quality[tr.frames, truth.persons.index(tr.speaker)] = tr.quality
            has = np.isfinite(truth.uv).all(-1) & np.isfinite(uv).all(-1)
            q.append(quality[has])
            err.append(np.linalg.norm(uv - truth.uv, axis=-1)[has])
            half.append(truth.diagonal[has] / 2)
            for frame, speakers in peaks.items():
                for speaker, (s, (u, v)) in speakers.items():
                    k = truth.persons.index(speaker)
                    if has[frame, k]:
                        score.append(s)
                        peak_err.append(math.dist((u, v), truth.uv[frame, k]) / (truth.diagonal[frame, k] / 2))
            views.append(f"{seq.name} {cam}")
    q_, e_, h_ = np.concatenate(q), np.concatenate(err), np.concatenate(half)
    if len(q_) < min_count:
        raise ValueError(f"calibrate: {len(q_)} judged instances on {len(views)} views, at least {min_count} needed")
    lost = e_ > h_
    theta2 = lower_tail_threshold(q_, lost, lost_share, min_count)
    theta2 = float(q_.min()) / 2 if theta2 is None else theta2
    theta1 = lower_tail_threshold(-q_, e_ <= good_px, good_share, min_count)  # an upper tail of q
    theta1 = 1.0 if theta1 is None else -theta1
    if not theta2 < theta1:  # q does not separate lost from good frames: keep the rule from acting on them
        theta1, theta2 = 1.0, float(q_.min()) / 2
    s_, pe = np.asarray(score), np.asarray(peak_err)
    theta_v = lower_tail_threshold(s_, pe > 1, lost_share, min_count) if len(s_) else None
    theta_v = float(s_.min()) if theta_v is None and len(s_) else theta_v
    return Calibration(theta1, theta2, math.nan if theta_v is None else theta_v, len(q_), float(lost.mean()), views)


def save_calibrated(model: STNet, calibration: Calibration, path: str | os.PathLike[str],
                    metadata: dict | None = None) -> Path:
    """Write `model` with its calibrated θv (in its configuration) and θ1, θ2 (in the header's
    ``metadata["thresholds"]``) to the checkpoint `path`."""
    c = calibration
    config = model.config if math.isnan(c.theta_v) else model.config.replace(theta_v=c.theta_v)
    calibrated = STNet(config)
    calibrated.load_state_dict(model.state_dict())
    record = {"theta1": c.theta1, "theta2": c.theta2, "theta_v": c.theta_v, "instances": c.instances,
              "lost_share": c.lost_share, "views": c.views}
    return save_checkpoint(calibrated, path, metadata={**(metadata or {}), "thresholds": record})
