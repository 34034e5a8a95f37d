"""Metrics: MAE, ACC, and MOTA/MOTP against motmetrics on random tracks."""

from __future__ import annotations

import math

import motmetrics as mm
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stnet.metrics import acc, clear_mot, image_gate, mae

GATE = image_gate(360, 288)


def random_tracks(seed: int, frames: int = 120, targets: int = 2, hyps: int = 2):
    """Targets on random walks; estimates near them with noise, drop-outs, bursts beyond the gate and swaps."""
    g = np.random.default_rng(seed)
    gt = np.cumsum(g.normal(0, 3, (frames, targets, 2)), axis=0) + g.uniform(40, 320, (1, targets, 2))
    gt[g.random((frames, targets)) < 0.1] = np.nan  # targets out of view
    hyp = np.full((frames, hyps, 2), np.nan)
    k = min(targets, hyps)
    hyp[:, :k] = gt[:, :k] + g.normal(0, g.uniform(3, 25), (frames, k, 2))
    hyp[g.random((frames, hyps)) < 0.1] = np.nan  # no estimate
    if hyps > targets:
        hyp[:, targets:] = g.uniform(0, 360, (frames, hyps - targets, 2))
    if k >= 2:
        s = g.integers(0, frames - 10)
        hyp[s:s + 10, [0, 1]] = hyp[s:s + 10, [1, 0]]  # an identity swap
    # estimates present where the target is absent (spurious)
    hyp[:, :k][np.isnan(gt[:, :k]).all(-1) & (g.random((frames, k)) < 0.5)] = 100.0
    return gt, hyp


def motmetrics_oracle(gt: np.ndarray, hyp: np.ndarray, gate: float) -> dict:
    acc_ = mm.MOTAccumulator(auto_id=True)
    for t in range(gt.shape[0]):
        oi = np.flatnonzero(np.isfinite(gt[t]).all(-1))
        hi = np.flatnonzero(np.isfinite(hyp[t]).all(-1))
        d2 = mm.distances.norm2squared_matrix(gt[t][oi], hyp[t][hi], max_d2=gate**2)
        acc_.update(oi.tolist(), hi.tolist(), np.sqrt(d2))
    s = mm.metrics.create().compute(
        acc_, metrics=["mota", "motp", "num_switches", "num_false_positives", "num_misses", "num_objects"])
    return {k: float(s[k].iloc[0]) for k in s.columns}


@given(seed=st.integers(0, 2**31), targets=st.integers(1, 3), hyps=st.integers(1, 3))
def test_clear_mot_matches_motmetrics(seed, targets, hyps):
    gt, hyp = random_tracks(seed, targets=targets, hyps=hyps)
    ours = clear_mot(gt, hyp, GATE)
    ref = motmetrics_oracle(gt, hyp, GATE)
    assert ours.num_gt == ref["num_objects"]
    assert ours.fp == ref["num_false_positives"] and ours.fn == ref["num_misses"]
    assert ours.ids == ref["num_switches"]
    assert ours.mota == pytest.approx(100 * ref["mota"], abs=1e-9)
    if ours.matches:
        assert ours.motp == pytest.approx(ref["motp"], rel=1e-9)


def test_paper_rule_counts():
    gt = np.array([[[10.0, 10.0]], [[10.0, 10.0]], [[10.0, 10.0]], [[np.nan, np.nan]]])
    hyp = np.array([[[12.0, 10.0]], [[60.0, 10.0]], [[np.nan, np.nan]], [[5.0, 5.0]]])
    s = clear_mot(gt, hyp, GATE, rule="paper")
    assert (s.fp, s.fn, s.ids, s.matches, s.num_gt) == (2, 1, 0, 1, 3)
    assert s.mota == pytest.approx(100 * (1 - 3 / 3)) and s.motp == pytest.approx(2.0)
    clear = clear_mot(gt, hyp, GATE)  # the far estimate is FP + FN under CLEAR
    assert (clear.fp, clear.fn) == (2, 2)


def test_mae_and_acc():
    gt = np.array([[0.0, 0.0], [0.0, 0.0], [np.nan, np.nan], [0.0, 0.0]])
    pred = np.array([[3.0, 4.0], [0.0, 1.0], [1.0, 1.0], [np.nan, np.nan]])
    assert mae(pred, gt) == pytest.approx(3.0)
    assert acc(pred, gt, np.full(4, 4.0)) == pytest.approx(100 / 3)  # 5 > 2, 1 <= 2, missing fails
    assert math.isnan(mae(np.full((2, 3), np.nan), np.zeros((2, 3))))
    assert image_gate(360, 288) == pytest.approx(30.735, abs=1e-3)


def test_bad_input():
    with pytest.raises(ValueError, match="same shape"):
        mae(np.zeros((3, 2)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"\(T, K, D\)"):
        clear_mot(np.zeros((3, 2)), np.zeros((3, 1, 2)), GATE)
    with pytest.raises(ValueError, match="rule"):
        clear_mot(np.zeros((3, 1, 2)), np.zeros((3, 1, 2)), GATE, rule="other")
    with pytest.raises(ValueError, match="gate"):
        clear_mot(np.zeros((3, 1, 2)), np.zeros((3, 1, 2)), 0.0)
