"""Baselines: CSRT follows a moving textured patch, boxes partly outside the image, bad boxes; the plain
3D GCF peak equals a point-by-point loop and finds a free-field source."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from avgeom import AcousticSetup, GCCStream, room_grid
from stnet.baselines import track_csrt, track_gcf3d, track_stgcf
from stnet.depth import MOUTH_OFFSET_M
from tests._reference import plain_lag_index, plain_maps
from tests._scenes import CAM, BlobSequence


def moving_patch_video(n: int = 30, start=(60.0, 80.0), velocity=(3.0, 1.5)):
    g = np.random.default_rng(0)
    background = g.integers(60, 120, (288, 360, 3), dtype=np.uint8)
    patch = g.integers(0, 256, (30, 24, 3), dtype=np.uint8)
    frames, centres = [], []
    for i in range(n):
        img = background.copy()
        x, y = int(start[0] + velocity[0] * i), int(start[1] + velocity[1] * i)
        img[y:y + 30, x:x + 24] = patch
        frames.append(img)
        centres.append((x + 12, y + 15))
    return frames, np.array(centres, dtype=float)


def test_csrt_follows_patch():
    frames, centres = moving_patch_video()
    tr = track_csrt(frames, np.arange(len(frames)) * 0.04, (60, 80, 24, 30))
    err = np.linalg.norm(tr.uv - centres, axis=1)
    assert tr.state[0] == "init" and np.median(err) < 3.0


def test_csrt_box_partly_outside_image():
    frames, _ = moving_patch_video(5, start=(0.0, 10.0))
    tr = track_csrt(frames, np.arange(5) * 0.04, (-10, 10, 34, 30))
    assert len(tr.frames) == 5 and np.isfinite(tr.uv).all()


def test_csrt_bad_boxes():
    frames, _ = moving_patch_video(2)
    with pytest.raises(ValueError, match="init_box"):
        track_csrt(frames, np.zeros(2), (10, 10, 0, 5))
    with pytest.raises(ValueError, match="does not overlap the 360x288 image"):
        track_csrt(frames, np.zeros(2), (-100, 10, 20, 20))
    tr = track_csrt(frames, np.zeros(2), (357.3, 80.6, 14.0, 21.5))  # 2.7 px inside: shifted inward
    assert np.isfinite(tr.uv).all()


def test_gcf3d_peak_is_the_plain_loops_and_finds_the_source(rig):
    seq = BlobSequence(rig, frames=8, offset=0.4)
    track = track_gcf3d(seq, CAM, step=0.1)
    assert track.state[-1] == "track" and np.isfinite(track.xyz).all()
    # oracle: the same audio frame's GCC read point by point over the same lattice
    setup = AcousticSetup.from_rig(rig)
    framing = GCCStream(setup).framing
    newest = framing.audio_frame(seq.times[-1], 1.0)
    samples = seq.audio.read(newest * framing.hop, newest * framing.hop + framing.length)
    gcc = setup.gcc(framing.frames(torch.as_tensor(samples))).numpy()[-1]
    points = room_grid(*rig.source_box, 0.1).numpy().reshape(-1, 3)
    lags = plain_lag_index(points, setup.mic_positions.numpy(), setup.pairs.numpy(), setup.fs, setup.max_lag)
    values = plain_maps(gcc, lags[None], np.ones((1, len(points)), bool))[0]
    np.testing.assert_allclose(track.xyz[-1], points[values.argmax()])
    np.testing.assert_allclose(track.uv[-1], rig.cameras[CAM].project(track.xyz[-1]))
    # the noise source sits at the first blob, 2.5 m deep: the 3D peak is near it
    source = rig.cameras[CAM].backproject(seq.centres[0, 0], np.float64(2.5))
    assert np.linalg.norm(track.xyz[-1] - source) < 0.3


def test_audio_only_with_continuous_depth_finds_the_source(rig):
    """The blob sequence's sound comes from person1's first position at 2.5 m: the continuous-depth AO
    finds it in 3D; the paper's AO puts it on a depth plane."""
    seq = BlobSequence(rig, frames=24, offset=0.4)
    cam = rig.cameras[CAM]
    depths = rig.depths("seq08", CAM)
    source = cam.backproject(torch.tensor(seq.centres[0, 0]), torch.tensor(2.5, dtype=torch.float64)).numpy()
    track = track_stgcf(seq, CAM, depths)
    heard = np.array([s == "track" for s in track.state])
    assert heard.sum() >= 10 and set(track.state) <= {"track", "no-depth", "no-audio"}
    assert np.linalg.norm(track.xyz[heard] - source, axis=1).max() < 0.05
    # the image position is the source raised to the face-box centre, as a face tracker reports
    raised = cam.project(torch.from_numpy(track.xyz[heard] + [0.0, 0.0, -MOUTH_OFFSET_M])).numpy()
    np.testing.assert_allclose(track.uv[heard], raised, atol=1e-9)
    paper = track_stgcf(seq, CAM, depths, depth="planes")
    on_plane = cam.depth(torch.from_numpy(paper.xyz[heard]))
    assert torch.isclose(on_plane[:, None], depths[None]).any(1).all()
    with pytest.raises(ValueError, match="depth"):
        track_stgcf(seq, CAM, depths, depth="nearest")
