"""GCC-PHAT: scale, sign, peaks at integer and fractional delays, silent frames, shapes and errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from avgeom.framing import Framing
from avgeom.gcc import gcc_phat
from avgeom.mics import all_pairs
from tests._reference import reference_gcc
from tests._signals import delayed_frame

N = 640
WINDOW = np.hamming(N)


def test_identical_frames_give_one_at_lag_zero():
    x = delayed_frame(np.zeros(2))
    g = gcc_phat(x, [[0, 1]], max_lag=10)
    assert g.shape == (1, 21)
    assert g[0, 10] == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(np.delete(g[0], 10), 0, atol=1e-12)


def test_equals_the_reference_pairwise_implementation():
    rng = np.random.default_rng(3)
    frames = rng.standard_normal((4, N)) * WINDOW
    ours = gcc_phat(frames)  # all lags -639 ... 639
    pairs = all_pairs(4).numpy()
    for p, (i, j) in enumerate(pairs):
        np.testing.assert_allclose(ours[p], reference_gcc(frames[i], frames[j])[1:-1], atol=1e-12)


@given(st.integers(-48, 48))
def test_peaks_at_an_integer_delay_with_the_design_sign(d):
    # mic 0 hears the source d samples after mic 1, so tau_01 = +d / fs and the peak is at lag +d
    g = gcc_phat(delayed_frame(np.array([float(d), 0.0])), [[0, 1]], max_lag=48)
    assert int(np.argmax(g[0])) - 48 == d
    assert g[0].max() > 0.5


@given(st.floats(-40.0, 40.0, allow_nan=False))
def test_peaks_within_half_a_sample_of_a_fractional_delay(d):
    # at a delay of k + 0.5 the two neighbouring lags tie; the window's edge effects break the tie either way
    frames = delayed_frame(np.array([d, 0.0]), seed=1)
    g = gcc_phat(frames, [[0, 1]], max_lag=48)
    assert abs(int(np.argmax(g[0])) - 48 - d) <= 0.5 + 0.01
    up = gcc_phat(frames, [[0, 1]], max_lag=48, upsample=8)
    assert abs((int(np.argmax(up[0])) - 48 * 8) / 8 - d) <= 1 / 16 + 0.05


def test_upsampled_gcc_keeps_the_scale_and_the_whole_lag_values():
    frames = delayed_frame(np.array([3.3, 0.0, -7.1]), seed=2)
    g = gcc_phat(frames, max_lag=20)
    up = gcc_phat(frames, max_lag=20, upsample=4)
    assert up.shape == (3, 161)
    np.testing.assert_allclose(up[:, ::4], g, atol=1e-12)
    same = gcc_phat(np.stack([frames[0], frames[0]]), [[0, 1]], max_lag=5, upsample=3)
    assert same[0, 15] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("scale", [0.0, 1e-30, 1e-12, 1.0])
def test_silent_tiny_and_constant_frames_are_finite(dtype, scale):
    frames = np.zeros((3, 16, N), dtype=dtype)
    frames[1] = scale
    frames[2, :, 100] = scale  # one click per channel
    g = gcc_phat(frames, max_lag=48)
    assert g.dtype == dtype and np.isfinite(g).all()
    np.testing.assert_array_equal(g[0], 0)  # an all-zero frame gives zeros, never NaN


def test_batched_over_leading_dimensions_and_kinds():
    x = torch.randn(2, 3, 5, N)
    g = gcc_phat(x, max_lag=7)
    assert isinstance(g, torch.Tensor) and g.shape == (2, 3, 10, 15) and g.dtype == torch.float32
    torch.testing.assert_close(g[1, 2], gcc_phat(x[1, 2], max_lag=7))
    frames = Framing.from_seconds(16000).frames(np.random.default_rng(0).standard_normal((16, 3200)).astype(np.float32))
    assert gcc_phat(frames, max_lag=48).shape == (9, 120, 97)


def test_one_forward_fft_per_channel_and_frame(monkeypatch):
    calls = []
    rfft = torch.fft.rfft

    def counting(x, *args, **kwargs):
        calls.append(tuple(x.shape))
        return rfft(x, *args, **kwargs)

    monkeypatch.setattr(torch.fft, "rfft", counting)
    gcc_phat(torch.randn(4, 16, N), max_lag=48)
    assert calls == [(4, 16, N)]  # 64 transforms, not 2 x 4 x 120


def test_bad_input():
    x = np.random.default_rng(0).standard_normal((8, N))
    with pytest.raises(ValueError, match=r"pairs: mic index out of range for 8 microphones.*8 channels"):
        gcc_phat(x, all_pairs(16))
    bad = x.copy()
    bad[3, 5] = np.nan
    with pytest.raises(ValueError, match="frames: contains NaN or infinite"):
        gcc_phat(bad)
    with pytest.raises(ValueError, match=r"max_lag: expected an integer in \[0, 639\]"):
        gcc_phat(x, max_lag=640)
    with pytest.raises(ValueError, match=r"frames: expected shape \(..., M, N\)"):
        gcc_phat(x[0])
    with pytest.raises(ValueError, match="upsample"):
        gcc_phat(x, upsample=0)
