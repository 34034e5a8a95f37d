"""Audio/video offset estimation on a simulated recording of a moving source with a known offset."""

from __future__ import annotations

import numpy as np
import pytest

from stnet.data import GroundTruth, read_av163_sequence, write_av163_sequence
from stnet.data.sync import estimate_av_offset

FS = 16000
DURATION = 3.0
HOP = 160  # samples: the moving source is simulated block-wise, 20 ms Hann blocks every 10 ms
OFFSET = 0.32  # seconds: the recorded frame times are this much early
F = 60
C = 343.0  # speed of sound of the simulation (pyroomacoustics' default), given to the estimator too


def _path(t: np.ndarray) -> np.ndarray:
    """A speaker walking round the table at about 1 m/s, mouth 0.3-0.5 m above it (world metres)."""
    return np.stack([0.9 * np.cos(1.1 * t + 0.3), 1.2 * np.sin(0.8 * t), 0.35 + 0.1 * np.sin(1.7 * t)], -1)


def _unknown(n: int) -> dict:
    return {"mouth2d": np.full((n, 2), np.nan), "face_box": np.full((n, 4), np.nan), "visible": np.zeros(n, bool)}


def _moving_source(signal: np.ndarray, mics: np.ndarray, c: float) -> np.ndarray:
    """Anechoic recording (M, N) of `signal` (N,) played along `_path`: each Hann-windowed block (50 %
    overlap, so the blocks sum back to the signal) goes through the direct-path impulse response of the
    block's centre, built as pyroomacoustics builds it (its fractional-delay filter, gain 1 / (4 pi d))."""
    import pyroomacoustics as pra

    taps = pra.constants.get("frac_delay_length")
    out = np.zeros((len(mics), len(signal) + 2 * HOP + 200 + taps))
    window = np.hanning(2 * HOP + 1)[:-1]
    padded = np.pad(signal, 2 * HOP)
    for b in range(len(signal) // HOP + 1):
        block = padded[b * HOP + HOP:b * HOP + 3 * HOP] * window  # samples b HOP - HOP ... b HOP + HOP
        distance = np.linalg.norm(_path(np.array(b * HOP / FS)) - mics, axis=-1)
        for m, d in enumerate(distance):
            whole, frac = divmod(d / c * FS, 1.0)
            start = b * HOP - HOP + int(whole) - taps // 2 + 2 * HOP  # out[2 HOP] is time 0
            out[m, start:start + 2 * HOP + taps - 1] += np.convolve(block, pra.fractional_delay(frac)) / (4 * np.pi * d)
    return out[:, 2 * HOP:2 * HOP + len(signal)]


@pytest.fixture(scope="module")
def recording(rig, tmp_path_factory):
    """White noise moving along `_path`, stored in the AV16.3 layout with cam1's frame times `OFFSET`
    early; a second, silent person sits still."""
    noise = np.random.default_rng(0).standard_normal(int(DURATION * FS))
    audio = _moving_source(noise, rig.mics.positions.numpy(), C)
    audio = (0.5 * audio / np.abs(audio).max()).astype(np.float32)

    true_times = np.arange(5, 5 + F) / 25  # when the frames were taken, on the audio clock
    speaker = GroundTruth(_path(true_times), speaking=np.ones(F), **_unknown(F))
    silent = GroundTruth(np.tile([0.5, -1.5, 0.4], (F, 1)), speaking=np.zeros(F), **_unknown(F))
    frames = {"cam1": (np.zeros((288, 360, 3), np.uint8) for _ in range(F))}
    folder = write_av163_sequence(tmp_path_factory.mktemp("sync"), "seq99-1p-0000", "av16.3", frames,
                                  {"cam1": true_times - OFFSET}, audio, FS,
                                  {"cam1": {"person1": speaker, "person2": silent}})
    return read_av163_sequence(folder)


def test_recovers_a_known_offset_within_one_video_frame(recording):
    est = estimate_av_offset(recording, "cam1", search_s=(-1.0, 1.0), c=C)
    assert abs(est.offset_s - OFFSET) < 0.04
    assert est.frames_used == F and est.contrast > 2.0
    assert est.candidates_s[0] == pytest.approx(-1.0) and est.candidates_s[-1] == pytest.approx(1.0)
    assert abs(est.candidates_s[np.argmax(est.score)] - OFFSET) < 0.04


def test_one_person_and_few_frames(recording):
    est = estimate_av_offset(recording, "cam1", person="person1", search_s=(0.0, 0.6), max_frames=20, c=C)
    assert abs(est.offset_s - OFFSET) < 0.04 and est.frames_used == 20


def test_bad_arguments(recording):
    with pytest.raises(KeyError, match="person3"):
        estimate_av_offset(recording, "cam1", person="person3")
    with pytest.raises(ValueError, match="no frame with a known mouth"):
        estimate_av_offset(recording, "cam1", person="person2")  # silent throughout
    with pytest.raises(ValueError, match="lo < hi"):
        estimate_av_offset(recording, "cam1", search_s=(1.0, -1.0))
