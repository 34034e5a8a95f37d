"""The paper's metrics: MAE (image px, world m), MOTA / MOTP with a Euclidean pixel gate, and ACC.

Tracks are arrays (T, K, D): T frames, K targets, D = 2 (pixels) or 3 (metres), NaN where a target has
no ground truth (absent, out of view) or a tracker has no estimate.

Two MOT counting rules (the reference code has none; docs/decisions.md, D20):
- `"clear"` (default): standard CLEAR-MOT. Per frame, each target keeps the estimate it was last matched
  to (in any earlier frame) while that estimate is present and within the gate; the remaining targets
  and estimates are matched by Hungarian assignment on the Euclidean distance within the gate; an
  unmatched target is a miss (FN), an unmatched estimate a false positive (FP), and a target matched to
  another estimate than last time an identity switch (IDS).
  An estimate beyond the gate therefore counts FP + FN. Agrees with motmetrics (tests).
- `"paper"`: the paper's wording for always-on trackers whose identity is fixed by construction (tracker
  k follows speaker k): a frame's estimate is an FP when its error to its own speaker exceeds the gate
  (or the speaker has no ground truth), an FN only when there is ground truth and no estimate; no IDS
  (drifting onto another speaker is an FP against one's own). MOTP is the mean error of the estimates
  within the gate.

MOTA = 100 (1 - (FP + FN + IDS) / number of ground-truth instances), in percent.
The gate is 1/15 of the image diagonal: 30.73 px for AV16.3's 360x288.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment


def image_gate(width: int, height: int) -> float:
    """The paper's false-positive gate, diagonal / 15 pixels."""
    return math.hypot(width, height) / 15.0


def _errors(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    pred, gt = np.asarray(pred, dtype=float), np.asarray(gt, dtype=float)
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt: expected the same shape, got {pred.shape} and {gt.shape}")
    return np.linalg.norm(pred - gt, axis=-1)


def mae(pred: np.ndarray, gt: np.ndarray) -> float:
    """Mean Euclidean error over every (frame, target) with ground truth and an estimate, (..., D) arrays.

    Units are the inputs' (px for image tracks, m for 3D). NaN if nothing is comparable."""
    e = _errors(pred, gt)
    e = e[np.isfinite(e)]
    return float(e.mean()) if e.size else math.nan


def acc(pred: np.ndarray, gt: np.ndarray, box_diagonal: np.ndarray) -> float:
    """ACC (%): share of ground-truth instances whose 2D error ≤ half the face box diagonal.

    A missing estimate counts as a failure. `box_diagonal` has the shape of the error, (...)."""
    e = _errors(pred, gt)
    has_gt = np.isfinite(np.asarray(gt, dtype=float)).all(-1)
    if not has_gt.any():
        return math.nan
    ok = np.where(np.isfinite(e), e <= 0.5 * np.asarray(box_diagonal, dtype=float), False)
    return 100.0 * float(ok[has_gt].mean())


@dataclass
class MotScore:
    mota: float  # percent
    motp: float  # mean matched distance, input units
    fp: int
    fn: int
    ids: int
    matches: int
    num_gt: int

    def as_dict(self) -> dict:
        return asdict(self)


def clear_mot(gt: np.ndarray, hyp: np.ndarray, gate: float, rule: str = "clear") -> MotScore:
    """MOTA / MOTP of estimates `hyp` (T, H, D) against ground truth `gt` (T, K, D), NaN = absent.

    `rule` is "clear" (standard CLEAR-MOT) or "paper" (identity fixed, tracker k <-> target k; needs
    H == K); see the module docstring.
    """
    gt, hyp = np.asarray(gt, dtype=float), np.asarray(hyp, dtype=float)
    if gt.ndim != 3 or hyp.ndim != 3 or gt.shape[0] != hyp.shape[0] or gt.shape[2] != hyp.shape[2]:
        raise ValueError(f"gt, hyp: expected (T, K, D) and (T, H, D) arrays, got {gt.shape} and {hyp.shape}")
    if not gate > 0:
        raise ValueError(f"gate: expected a positive distance, got {gate}")
    if rule == "clear":
        return _clear(gt, hyp, gate)
    if rule == "paper":
        if gt.shape != hyp.shape:
            raise ValueError(f"rule 'paper' pairs tracker k with target k: shapes differ, {gt.shape} vs {hyp.shape}")
        return _paper(gt, hyp, gate)
    raise ValueError(f"rule: expected 'clear' or 'paper', got {rule!r}")


def _clear(gt: np.ndarray, hyp: np.ndarray, gate: float) -> MotScore:
    fp = fn = ids = matches = num_gt = 0
    dist_sum = 0.0
    last_match: dict[int, int] = {}  # target -> estimate it was last matched to (kept across misses)
    for t in range(gt.shape[0]):
        objs = np.flatnonzero(np.isfinite(gt[t]).all(-1))
        hyps = np.flatnonzero(np.isfinite(hyp[t]).all(-1))
        num_gt += len(objs)
        d = np.linalg.norm(gt[t][objs][:, None] - hyp[t][hyps][None], axis=-1) if len(objs) and len(hyps) \
            else np.zeros((len(objs), len(hyps)))
        d[d > gate] = np.nan
        current: dict[int, int] = {}
        free_o, free_h = list(range(len(objs))), list(range(len(hyps)))
        for i, o in enumerate(objs):  # continuity: keep the last match while it is within the gate
            h = last_match.get(int(o))
            if h is not None and h in hyps:
                j = int(np.flatnonzero(hyps == h)[0])
                if j in free_h and np.isfinite(d[i, j]):
                    current[int(o)] = h
                    dist_sum += d[i, j]
                    free_o.remove(i)
                    free_h.remove(j)
        if free_o and free_h:
            sub = d[np.ix_(free_o, free_h)]
            cost = np.where(np.isfinite(sub), sub, 1e12)
            for r, c in zip(*linear_sum_assignment(cost)):
                if np.isfinite(sub[r, c]):
                    o, h = int(objs[free_o[r]]), int(hyps[free_h[c]])
                    if o in last_match and last_match[o] != h:
                        ids += 1
                    current[o] = h
                    dist_sum += sub[r, c]
        matches += len(current)
        fn += len(objs) - len(current)
        fp += len(hyps) - len(current)
        last_match.update(current)
    return _score(fp, fn, ids, matches, num_gt, dist_sum)


def _paper(gt: np.ndarray, hyp: np.ndarray, gate: float) -> MotScore:
    e = np.linalg.norm(gt - hyp, axis=-1)
    has_gt = np.isfinite(gt).all(-1)
    has_est = np.isfinite(hyp).all(-1)
    within = has_gt & has_est & (e <= gate)
    fp = int((has_est & ~within).sum())
    fn = int((has_gt & ~has_est).sum())
    return _score(fp, fn, 0, int(within.sum()), int(has_gt.sum()), float(e[within].sum()))


def _score(fp: int, fn: int, ids: int, matches: int, num_gt: int, dist_sum: float) -> MotScore:
    mota = 100.0 * (1.0 - (fp + fn + ids) / num_gt) if num_gt else math.nan
    motp = dist_sum / matches if matches else math.nan
    return MotScore(mota, motp, fp, fn, ids, matches, num_gt)
