"""Analysis frames and the audio <-> video frame mapping."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from avgeom.framing import Framing, frame_audio


def test_paper_framing_at_16khz():
    f = Framing.from_seconds(16000)
    assert (f.length, f.hop) == (640, 320)
    assert Framing.from_seconds(48000).length == 1920 and Framing.from_seconds(96000).hop == 1920


def test_frames_are_hamming_windowed_slices():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((3, 16000)).astype(np.float32)
    frames = frame_audio(x, 16000)
    assert isinstance(frames, np.ndarray) and frames.dtype == np.float32
    assert frames.shape == (49, 3, 640)  # 1 + (16000 - 640) // 320; the partial last frame is dropped
    for t in (0, 7, 48):
        np.testing.assert_allclose(frames[t], x[:, 320 * t: 320 * t + 640] * np.hamming(640), rtol=1e-6, atol=1e-7)


def test_frames_keep_torch_and_float64():
    x = torch.randn(2, 1000, dtype=torch.float64)
    out = Framing(8000.0, 200, 100).frames(x)
    assert isinstance(out, torch.Tensor) and out.dtype == torch.float64 and out.shape == (9, 2, 200)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_samples_are_rejected_with_their_position(bad):
    x = np.zeros((4, 2000), dtype=np.float32)
    x[2, 1234] = bad
    with pytest.raises(ValueError, match=r"signal: NaN or infinite sample at channel 2, sample 1234"):
        frame_audio(x, 16000)


def test_signal_shorter_than_a_frame_is_rejected():
    with pytest.raises(ValueError, match="shorter than one analysis frame of 640 samples"):
        frame_audio(np.zeros((16, 639), dtype=np.float32), 16000)
    with pytest.raises(ValueError, match=r"signal: expected shape \(channels, samples\)"):
        frame_audio(np.zeros(1000, dtype=np.float32), 16000)


def test_bad_framing_parameters():
    with pytest.raises(ValueError, match="fs"):
        Framing(0.0, 640, 320)
    with pytest.raises(ValueError, match="length, hop"):
        Framing(16000.0, 640, 0)


@given(st.integers(0, 100_000))
def test_paper_mapping_fa_is_2fr_minus_2(fr):
    assert Framing.from_seconds(16000).audio_frame(fr, 25.0) == 2 * fr - 2


def test_mapping_accepts_arrays():
    f = Framing.from_seconds(16000)
    np.testing.assert_array_equal(f.audio_frame(np.arange(5), 25.0), [-2, 0, 2, 4, 6])
    np.testing.assert_array_equal(f.video_frame(np.array([0, 1, 2, 3]), 25.0), [1, 2, 2, 3])


@given(
    fs=st.sampled_from([8000.0, 16000.0, 44100.0, 48000.0, 96000.0]),
    fps=st.sampled_from([15.0, 25.0, 29.97, 30.0]),
    length_s=st.sampled_from([0.02, 0.04, 0.064]),
    hop_frac=st.sampled_from([0.25, 0.5, 1.0]),
    fr=st.integers(2, 10_000),
)
def test_the_audio_frame_of_a_video_frame_is_the_last_one_complete_at_its_timestamp(fs, fps, length_s, hop_frac, fr):
    f = Framing.from_seconds(fs, length_s, length_s * hop_frac)
    a = f.audio_frame(fr, fps)
    end = lambda i: (i * f.hop + f.length) / fs  # noqa: E731
    stamp = fr / fps
    assert end(a) <= stamp + 1e-9 and end(a + 1) > stamp - 1e-9
    # video_frame is the first video frame that can use an audio frame, so it inverts audio_frame
    v = f.video_frame(a, fps)
    assert v <= fr and f.audio_frame(v, fps) >= a and f.audio_frame(v - 1, fps) < a
