"""TDOA properties, the geometry's lag bound and integer lag tables."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from avgeom import AcousticSetup, Framing, LagTable, all_pairs, gcf_at, lag_table, max_lag_samples, tdoa
from avgeom.roomsim import simulate

coords = st.floats(-5, 5, allow_nan=False, allow_infinity=False)
points = arrays(np.float64, st.tuples(st.integers(1, 6), st.just(3)), elements=coords)
mics = arrays(np.float64, st.tuples(st.integers(3, 6), st.just(3)), elements=coords)


def av163_mics() -> np.ndarray:
    angles = np.deg2rad(-180 + 45 * np.arange(8))
    ring = 0.1 * np.stack([np.cos(angles), np.sin(angles), np.zeros(8)], axis=1)
    return np.concatenate([ring + np.array([0, 0.4, 0]), ring + np.array([0, -0.4, 0])])


@given(points, mics)
def test_antisymmetric_in_the_pair(p, m):
    pairs = all_pairs(len(m))
    np.testing.assert_allclose(tdoa(p, m, pairs), -tdoa(p, m, pairs.flip(1)), atol=1e-15)


@given(points, mics, st.sampled_from([340.0, 343.0, 1500.0]))
def test_bounded_by_the_mic_distance_over_c(p, m, c):
    pairs = all_pairs(len(m)).numpy()
    spacing = np.linalg.norm(m[pairs[:, 0]] - m[pairs[:, 1]], axis=1)
    assert np.all(np.abs(tdoa(p, m, pairs, c)) <= spacing / c + 1e-12)


@given(points, mics)
def test_delays_add_along_a_chain_of_mics(p, m):
    tau = tdoa(p, m, [[0, 1], [1, 2], [0, 2]])
    np.testing.assert_allclose(tau[:, 0] + tau[:, 1], tau[:, 2], atol=1e-12)


def test_sign_positive_when_farther_from_mic_i():
    m = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
    assert tdoa([2.0, 0.0, 0.0], m, [[0, 1]])[0] == pytest.approx(1.0 / 340.0)
    assert tdoa(torch.tensor([[-2.0, 0.0, 0.0]]), torch.tensor(m), c=343.0).item() == pytest.approx(-1.0 / 343.0)


def test_kinds_dtypes_batching_and_default_pairs():
    m = av163_mics()
    p = np.random.default_rng(0).uniform(-2, 2, (2, 3, 4, 3))
    out = tdoa(p, m)
    assert isinstance(out, np.ndarray) and out.shape == (2, 3, 4, 120)
    t32 = tdoa(torch.as_tensor(p, dtype=torch.float32), torch.as_tensor(m, dtype=torch.float32))
    assert t32.dtype == torch.float32
    np.testing.assert_allclose(t32.numpy(), out, atol=2e-7 / 340 * 50)
    np.testing.assert_array_equal(out[1, 2, 3], tdoa(p[1, 2, 3], m))


def test_differentiable_in_points_and_mics():
    p = torch.tensor([[0.7, 1.1, 0.6], [-0.5, 2.0, 1.0]], dtype=torch.float64, requires_grad=True)
    m = torch.as_tensor(av163_mics()[:5]).requires_grad_()
    assert torch.autograd.gradcheck(lambda a, b: tdoa(a, b), (p, m))


def test_max_lag_from_geometry():
    m = av163_mics()
    assert max_lag_samples(m, 16000) == 48  # 1.0 m: 47.06 samples
    assert max_lag_samples(m, 48000, c=343.0) == 140
    assert max_lag_samples(m, 16000, [[0, 4]]) == 10  # 0.2 m: 9.41 samples


def test_lag_table_rounds_half_to_even_like_rint():
    # c = fs = 1 and mics 5 m apart on the x axis: a point at x between them has tau * fs = 2 x - 5 exactly
    m = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
    p = np.stack([[2.75, 3.25, 1.25, 0.5], np.zeros(4), np.zeros(4)], axis=1)
    table = lag_table(p, m, lag_rate=1.0, c=1.0)
    np.testing.assert_array_equal(table.lags[:, 0], [0, 2, -2, -4])  # 0.5, 1.5, -2.5, -4
    assert table.max_lag == 5 and table.lags.dtype == np.int64
    np.testing.assert_array_equal(table.index[:, 0], [5, 7, 3, 1])


def test_lag_table_matches_rint_on_a_volume():
    m = av163_mics()
    p = np.random.default_rng(1).uniform([-1.8, -3, 0], [1.8, 2, 1.5], (5000, 3))
    table = lag_table(p, m, 16000)
    np.testing.assert_array_equal(table.lags, np.rint(tdoa(p, m) * 16000))
    assert np.abs(table.lags).max() <= 48


def test_lag_table_rate_and_width_checks():
    table = lag_table(np.ones((2, 3)), av163_mics(), 16000)
    table.check(16000, 97)
    with pytest.raises(ValueError, match="built for a 16000 Hz lag rate, not 48000 Hz"):
        table.check(48000)
    with pytest.raises(ValueError, match="expected 97 lags"):
        table.check(16000, 1281)
    assert isinstance(table, LagTable)


def test_lag_table_bad_input():
    m = av163_mics()
    with pytest.raises(ValueError, match="points: contains NaN"):
        lag_table([[np.nan, 0, 0]], m, 16000)
    with pytest.raises(ValueError, match="max_lag: 3 samples is less than the largest lag"):
        lag_table([[3.0, 0.0, 0.5]], m, 16000, max_lag=3)
    with pytest.raises(ValueError, match=r"mic_positions: expected shape \(M, 3\)"):
        tdoa([0, 0, 1], [[0, 0], [1, 1]])
    with pytest.raises(ValueError, match="pairs: mic index out of range for 16"):
        tdoa([0, 0, 1], m, [[0, 16]])
    with pytest.raises(ValueError, match=r"points: expected shape \(..., 3\)"):
        tdoa([0, 1], m)


RATE_TAKERS = {
    "tdoa c": lambda r: tdoa(np.ones((2, 3)), av163_mics(), c=r),
    "max_lag_samples fs": lambda r: max_lag_samples(av163_mics(), r),
    "max_lag_samples c": lambda r: max_lag_samples(av163_mics(), 16000, c=r),
    "lag_table lag_rate": lambda r: lag_table(np.ones((2, 3)), av163_mics(), r),
    "lag_table c": lambda r: lag_table(np.ones((2, 3)), av163_mics(), 16000, c=r),
    "gcf_at lag_rate": lambda r: gcf_at(np.zeros((1, 120, 97)), np.ones((2, 3)), av163_mics(), r),
    "gcf_at c": lambda r: gcf_at(np.zeros((1, 120, 97)), np.ones((2, 3)), av163_mics(), 16000, c=r),
    "AcousticSetup fs": lambda r: AcousticSetup(av163_mics(), None, r),
    "AcousticSetup c": lambda r: AcousticSetup(av163_mics(), None, 16000, c=r),
    "Framing fs": lambda r: Framing(r, 640, 320),
    "Framing.from_seconds fs": lambda r: Framing.from_seconds(r),
    "Framing.audio_frame fps": lambda r: Framing.from_seconds(16000).audio_frame(10, r),
    "Framing.video_frame fps": lambda r: Framing.from_seconds(16000).video_frame(10, r),
    "simulate fs": lambda r: simulate(np.zeros(100), [0.0, 0.0, 1.0], av163_mics(), r),
    "simulate c": lambda r: simulate(np.zeros(100), [0.0, 0.0, 1.0], av163_mics(), 16000, c=r),
}


@pytest.mark.parametrize("taker", sorted(RATE_TAKERS))
@pytest.mark.parametrize("rate", [0, 0.0, -340.0, float("nan"), float("inf"), "fast", None])
def test_every_rate_and_speed_of_sound_is_checked(taker, rate):
    """c = 0 used to raise ZeroDivisionError and c < 0, fs <= 0 or NaN passed silently."""
    name = taker.rsplit(" ", 1)[1]
    with pytest.raises(ValueError, match=rf"^{name}: expected a finite number > 0, got "):
        RATE_TAKERS[taker](rate)
