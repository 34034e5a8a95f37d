"""The audio-visual particle filter `pf`: its pieces against plain oracles, and whole runs on scenes where its
behaviour is known (an anechoic talker; the light off; two speakers)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stnet.baselines.pf import (
    PFConfig,
    modality_weights,
    systematic_resample,
    track_pf,
)
from stnet.data.av163 import read_av163_sequence
from stnet.sim import simulate
from stnet.tracker import initial_boxes
from tests._scenes import BlobSequence

CAM = "cam1"


@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=60), st.integers(0, 2**32 - 1))
def test_systematic_resampling_keeps_each_share_to_one_copy(raw, seed):
    w = np.asarray(raw) + 1e-3
    w /= w.sum()
    counts = np.bincount(systematic_resample(w, np.random.default_rng(seed)), minlength=len(w))
    assert counts.sum() == len(w)
    assert np.all(np.abs(counts - len(w) * w) < 1 + 1e-9)  # floor or ceil of N w_i


def test_fusion_hands_over_to_the_reliable_modality():
    assert modality_weights(0.8, 0.0) == (1.0, 0.0)
    assert modality_weights(0.0, 0.4) == (0.0, 1.0)
    assert modality_weights(0.0, 0.0) == (0.0, 0.0)
    a_v, a_a = modality_weights(0.6, 0.2)
    assert a_v == pytest.approx(0.75) and a_a == pytest.approx(0.25)


def test_bad_parameters_and_boxes_are_named(rig):
    with pytest.raises(ValueError, match="particles"):
        PFConfig(particles=0)
    with pytest.raises(ValueError, match="damping"):
        PFConfig(damping=1.5)
    seq = BlobSequence(rig, frames=3)
    with pytest.raises(ValueError, match="init_box"):
        track_pf(seq, CAM, {"person1": (0, (10.0, 10.0, 0.0, 5.0))})
    with pytest.raises(ValueError, match="init_box"):
        track_pf(seq, CAM, {"person1": (0, (900.0, 10.0, 20.0, 20.0))})


@pytest.fixture(scope="module")
def talker(tmp_path_factory):
    """A seated talker, 2 s, one camera, no reverberation."""
    folder = simulate("sot-sit", 5, tmp_path_factory.mktemp("pf"), 2.0, cameras=[CAM], rt60=0.0, workers=1,
                      progress=False)
    return read_av163_sequence(folder)


def _errors(seq, track):
    truth = seq.truth(CAM)[track.speaker]
    box = truth.face_box[track.frames]
    e2d = np.linalg.norm(track.uv - (box[:, :2] + box[:, 2:] / 2), axis=1)
    e3d = np.linalg.norm(track.xyz - truth.mouth3d[track.frames], axis=1)
    return e2d, e3d


def test_anechoic_talker_converges_to_the_mouth(talker):
    (track,) = track_pf(talker, CAM, initial_boxes(talker, CAM))
    e2d, e3d = _errors(talker, track)
    half = len(e3d) // 2
    assert e3d[half:].mean() < 0.12  # measured 0.084 m
    assert e2d.mean() < 5.0  # measured 2.5 px
    assert set(track.state[1:]) <= {"av", "video"}  # the light is on: vision takes part throughout


class _LightOff:
    """A view of a sequence whose frames after the first are black (the light goes off)."""

    def __init__(self, sequence):
        self.sequence = sequence

    def __getattr__(self, name):
        return getattr(self.sequence, name)

    def frame(self, cam, index):
        image = self.sequence.frame(cam, index)
        return image if index == 0 else np.zeros_like(image)


def test_with_the_light_off_it_follows_the_audio(talker):
    dark = _LightOff(talker)
    first, (x, y, w, h) = initial_boxes(talker, CAM)["person1"]
    start = {"person1": (first, (x + 1.5 * w, y, w, h))}  # started beside the talker
    (track,) = track_pf(dark, CAM, start)
    e2d, e3d = _errors(talker, track)
    half = len(e3d) // 2
    assert e3d[half:].mean() < 0.08  # measured 0.044 m, from 33 px beside the talker
    assert e2d[half:].mean() < 12.0  # measured 7.6 px (the mouth is 9 cm in front of the head centre)
    assert set(track.state[4:]) == {"audio"}  # once 4 audio frames exist, the audio leads alone
    (deaf,) = track_pf(dark, CAM, start, PFConfig(audio_sharpness=1e-4))  # the same without listening
    assert _errors(talker, deaf)[0][half:].mean() > 3 * e2d[half:].mean()  # measured 48.9 px


def test_two_speakers_one_filter_each_and_seeded(rig):
    seq = BlobSequence(rig, frames=12)
    boxes = initial_boxes(seq, CAM)
    tracks = track_pf(seq, CAM, boxes)
    assert [t.speaker for t in tracks] == ["person1", "person2"]
    for k, track in enumerate(tracks):  # the blobs are 95 px apart; the audio stays where blob 1 started
        errors = np.linalg.norm(track.uv[:, None] - seq.centres[track.frames], axis=-1)  # (F, 2 blobs)
        assert errors[:, k].mean() < 12.0 and (errors[:, 1 - k] > 60).all()
        assert np.isfinite(track.xyz).all()
    again = track_pf(seq, CAM, boxes)
    other = track_pf(seq, CAM, boxes, PFConfig(seed=1))
    np.testing.assert_array_equal(tracks[0].xyz, again[0].xyz)
    assert not np.array_equal(tracks[0].xyz, other[0].xyz)
