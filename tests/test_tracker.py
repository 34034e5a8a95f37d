"""The STNet tracker on a tiny synthetic sequence: coloured blobs moving over a textured background, heard
by the AV16.3 arrays as white noise from the first blob's position (exact delays), with a randomly
initialised `lite` model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from torch import nn

import avgeom
from stnet.model import STNet
from stnet.tracker import (
    Estimate,
    StreamingTracker,
    TrackerConfig,
    decide,
    default_depths,
    initial_boxes,
    track_sequence,
)
from tests._scenes import CAM, DEPTHS, FS, RADIUS, BlobSequence


class ConstantQuality(nn.Module):
    """Stands in for the QAM: quality q for every sample."""

    def __init__(self, q: float) -> None:
        super().__init__()
        self.q = q

    def forward(self, visual: torch.Tensor, audio: torch.Tensor, fused: torch.Tensor) -> torch.Tensor:
        return torch.full((visual.shape[0],), self.q)


@pytest.fixture(scope="module")
def model() -> STNet:
    torch.manual_seed(0)
    return STNet("lite")


@pytest.fixture(scope="module")
def seq(rig) -> BlobSequence:
    return BlobSequence(rig)


@pytest.fixture(scope="module")
def tracks(model, seq):
    return track_sequence(model, seq, CAM, depths=DEPTHS, progress=False)


def _tags(state: str) -> set[str]:
    return set(state.split("+"))


def test_tracks_fields_and_shapes(tracks, seq):
    assert [t.speaker for t in tracks] == ["person1", "person2"]
    for t in tracks:
        n = len(seq.times)
        assert t.frames.tolist() == list(range(n)) and np.allclose(t.times, seq.times)
        assert t.uv.shape == (n, 2) and t.xyz.shape == (n, 3) and t.quality.shape == (n,)
        assert np.isfinite(t.uv).all() and np.isfinite(t.xyz).all()
        assert ((t.quality > 0) & (t.quality < 1)).all()
        assert len(t.state) == n and all(isinstance(s, str) and s for s in t.state)


def test_deterministic(model, seq, tracks):
    again = track_sequence(model, seq, CAM, depths=DEPTHS, progress=False)
    for a, b in zip(tracks, again):
        assert np.array_equal(a.uv, b.uv) and np.array_equal(a.xyz, b.xyz) and a.state == b.state
        assert np.array_equal(a.quality, b.quality)


def test_streaming_matches_whole_sequence(model, seq, rig, tracks):
    tracker = StreamingTracker(model, rig, CAM, DEPTHS)
    boxes = initial_boxes(seq, CAM)
    for s, (_, box) in boxes.items():
        tracker.add_speaker(s, seq.frame(CAM, 0), box)
    fed, out = 0, []
    for i, t in enumerate(seq.times):
        stop = int(np.floor(t * FS + 1e-6))
        for a in range(fed, stop, 777):  # odd block sizes: the GCC must not depend on them
            tracker.push_audio(seq.audio.read(a, min(stop, a + 777)))
        fed = stop
        out.append(tracker.push_frame(seq.frame(CAM, i), float(t)))
    assert all(isinstance(e, Estimate) for row in out for e in row)
    for j, track in enumerate(tracks):
        uv = np.array([(row[j].u, row[j].v) for row in out])
        # GCC batches of other sizes round differently (float32 network): equal to a 1e-4 px
        np.testing.assert_allclose(uv, track.uv, rtol=0, atol=1e-4)
        assert [row[j].state for row in out] == track.state


def test_3d_is_the_backprojection_at_an_acoustic_depth(model, seq, rig, tracks):
    cam = rig.cameras[CAM]
    paper = track_sequence(model, seq, CAM, depths=DEPTHS, config=TrackerConfig(depth="dkmax"), progress=False)
    for t in paper:
        depth = cam.depth(torch.from_numpy(t.xyz))
        assert torch.isclose(depth[:, None], DEPTHS[None]).any(1).all()  # one of the depth planes
        torch.testing.assert_close(cam.backproject(torch.from_numpy(t.uv), depth), torch.from_numpy(t.xyz))
    np.testing.assert_array_equal(paper[0].uv, tracks[0].uv)  # the 3D does not change the image track
    shifted = track_sequence(model, seq, CAM, depths=DEPTHS, config=TrackerConfig(depth="dkmax", z_offset_m=-0.1),
                             progress=False)
    np.testing.assert_allclose(shifted[0].xyz[:, 2], paper[0].xyz[:, 2] - 0.1, atol=1e-12)
    np.testing.assert_array_equal(shifted[0].uv, paper[0].uv)


def test_ray_depth_finds_the_sound_source(seq, rig, tracks):
    """The blob sequence's sound comes from person1's first position at 2.5 m: the default 3D output
    (audio along the ray, Kalman) finds it there, not on a depth plane."""
    cam = rig.cameras[CAM]
    source = cam.backproject(torch.tensor(seq.centres[0, 0]), torch.tensor(2.5, dtype=torch.float64)).numpy()
    heard = np.array(["no-depth" not in s for s in tracks[0].state])
    assert heard.sum() >= 3
    assert np.linalg.norm(tracks[0].xyz[heard] - source, axis=1).max() < 0.05
    depth = cam.depth(torch.from_numpy(tracks[0].xyz))
    assert not torch.isclose(depth[:, None], DEPTHS[None], atol=1e-3).any()


def test_first_frames_without_audio_history(model, rig):
    seq = BlobSequence(rig, frames=4, offset=0.0)
    states = track_sequence(model, seq, CAM, depths=DEPTHS, progress=False)[0].state
    assert all("no-audio" in _tags(s) for s in states)  # 15 frames of history need 0.32 s of audio


def test_audio_shorter_than_video(model, rig):
    seq = BlobSequence(rig, frames=8, audio_s=0.5)
    t = track_sequence(model, seq, CAM, depths=DEPTHS, progress=False)[0]
    late = seq.times > 0.5
    assert all("no-audio" in _tags(s) for s in np.array(t.state)[late])
    assert not any("no-audio" in _tags(s) for s in np.array(t.state)[~late])
    assert np.isfinite(t.uv).all() and np.isfinite(t.xyz).all()


def test_bad_frames_reuse_the_previous_one(model, rig):
    seq = BlobSequence(rig, frames=5, bad=(0, 2))
    t = track_sequence(model, seq, CAM, depths=DEPTHS, progress=False)[0]
    assert t.frames.tolist() == [1, 2, 3, 4]  # frame 0 unreadable: the tracker starts on frame 1
    assert "bad-frame" in _tags(t.state[1]) and not any("bad-frame" in _tags(s) for s in t.state[::2])


def test_speaker_leaving_the_view_and_box_partly_outside(rig):
    seq = BlobSequence(rig, frames=6, starts=((352.0, 20.0),), velocity=(20.0, -10.0))
    torch.manual_seed(0)
    leaving = STNet("lite")  # a network that always answers "at the crop's top-right corner"
    with torch.no_grad():
        leaving.position_head.cells[:] = torch.tensor([119.0, 0.0])
    t = track_sequence(leaving, seq, CAM, depths=DEPTHS, progress=False)[0]
    assert seq.truth(CAM)["person1"].face_box[0, 0] + 2 * RADIUS > 360  # the initial box crosses the edge
    assert np.isfinite(t.uv).all() and np.isfinite(t.xyz).all()
    assert ((t.uv >= 0) & (t.uv <= [359, 287])).all()
    assert all("clamped" in _tags(s) for s in t.state[1:])  # beyond the corner every frame: the tracker says so
    np.testing.assert_allclose(t.uv[1:], np.broadcast_to([359.0, 0.0], t.uv[1:].shape))
    margin = track_sequence(leaving, seq, CAM, depths=DEPTHS, config=TrackerConfig(margin_px=30), progress=False)[0]
    np.testing.assert_allclose(margin.uv[1:], np.broadcast_to([389.0, -30.0], margin.uv[1:].shape))


def test_edge_template_is_renewed_once_inside(rig):
    """A speaker starting at the image edge (template square partly padding) gets a new initial template
    once, on the first frame its square is wholly inside, only with `renew_edge_template` (the default)."""
    seq = BlobSequence(rig, frames=8, starts=((350.0, 120.0),), velocity=(-10.0, 0.0))
    torch.manual_seed(0)
    walker = STNet("lite")  # answers 10 px left of the crop's centre: the estimate walks left 10 px a frame
    with torch.no_grad():
        walker.position_head.cells[:] = torch.tensor([50.0, 60.0])
    box = seq.truth(CAM)["person1"].face_box[0]
    half = max(box[2], box[3]) * walker.config.template_context / 2
    assert box[0] + box[2] / 2 + half > 360, "the initial template square leaves the image"
    plain = track_sequence(walker, seq, CAM, depths=DEPTHS, progress=False,
                           config=TrackerConfig(renew_edge_template=False))[0]
    assert not any("renew" in _tags(s) for s in plain.state)
    renewed = track_sequence(walker, seq, CAM, depths=DEPTHS, progress=False)[0]
    inside = renewed.uv[:, 0] <= 360 - half
    marked = ["renew" in _tags(s) for s in renewed.state]
    assert sum(marked) == 1 and marked.index(True) == int(np.argmax(inside)) > 0
    np.testing.assert_array_equal(plain.uv[:marked.index(True) + 1], renewed.uv[:marked.index(True) + 1])


def test_recentre_moves_the_next_crop_and_says_so(model, rig, seq):
    tracker = StreamingTracker(model, rig, CAM, DEPTHS, TrackerConfig(depth="dkmax"))
    box = seq.truth(CAM)["person1"].face_box[0]
    tracker.add_speaker("p", seq.frame(CAM, 0), tuple(box))
    state = tracker.speakers["p"]
    state.template = torch.zeros_like(state.initial)  # as after a template update
    state.coast_start = 0.0  # as while coasting
    tracker.recentre("p", (120.0, 90.0))
    assert state.centre == (120.0, 90.0) and state.template is state.initial and not state.history
    assert not state.coasting and state.coast_start is None  # the coast ends: its limit counts anew
    (e,) = tracker.push_frame(seq.frame(CAM, 1), float(seq.frame_times(CAM)[1]))
    assert "recentre" in _tags(e.state)
    (e,) = tracker.push_frame(seq.frame(CAM, 2), float(seq.frame_times(CAM)[2]))
    assert "recentre" not in _tags(e.state)
    with pytest.raises(KeyError, match="'q' is not tracked"):
        tracker.recentre("q", (1.0, 1.0))
    with pytest.raises(ValueError, match="uv"):
        tracker.recentre("p", (float("nan"), 1.0))


def _red_finder() -> STNet:
    """A `lite` model whose visual observation is the red blob: max F^v = its pixel count in the crop, o_t
    its centroid, found where more than 20 of its pixels are in the crop (an exact oracle for the tests)."""
    torch.manual_seed(0)
    finder = STNet("lite")
    real = finder.observe

    def observe(template, crops):
        visual, observation = real(template, crops)
        red = ((crops[:, 0] > 200) & (crops[:, 1] < 80)).double()  # (B, S, S)
        count = red.sum((1, 2))
        v, u = torch.meshgrid(*(torch.arange(crops.shape[-1], dtype=torch.float64),) * 2, indexing="ij")
        centre = torch.stack([(red * u).sum((1, 2)), (red * v).sum((1, 2))], 1) / count.clamp(min=1)[:, None]
        return visual, observation._replace(score=count, center=centre.float(), found=count > 20)

    finder.observe = observe
    return finder


def test_a_lost_speaker_is_reacquired_over_the_whole_image(rig):
    """A speaker who jumps farther than the search crop each frame is lost by the crop ("no-face");
    `reacquire` finds it over the whole image, at the right place, and the scan respects other speakers."""
    seq = BlobSequence(rig, frames=4, starts=((60.0, 60.0),), velocity=(90.0, 60.0))
    finder, truth = _red_finder(), seq.centres[:, 0]
    own = TrackerConfig(observer="stnet")
    lost = track_sequence(finder, seq, CAM, depths=DEPTHS, config=own, progress=False)[0]
    assert lost.frames.tolist() == [0, 1, 2, 3]  # frame 0: the blob is where it starts, in the crop
    assert all("no-face" in _tags(s) and "reacquire" not in _tags(s) for s in lost.state[1:])
    assert (np.linalg.norm(lost.uv[1:] - truth[1:], axis=1) > 60).all()
    found = track_sequence(finder, seq, CAM, depths=DEPTHS, config=dataclasses.replace(own, reacquire=1),
                           progress=False)[0]
    assert all("reacquire" in _tags(s) for s in found.state[1:])
    np.testing.assert_allclose(found.uv[1:], truth[1:], atol=0.5)
    every2 = track_sequence(finder, seq, CAM, depths=DEPTHS, config=dataclasses.replace(own, reacquire=2),
                            progress=False)[0]  # the first scan on the second frame without a face
    assert ["reacquire" in _tags(s) for s in every2.state[1:3]] == [False, True]
    tracker = StreamingTracker(finder, rig, CAM, DEPTHS, dataclasses.replace(own, reacquire=1))
    tracker.add_speaker("p", seq.frame(CAM, 0), tuple(seq.truth(CAM)["person1"].face_box[0]))
    assert tracker._scan(seq.frame(CAM, 2), "p", [], False).tolist() == pytest.approx(truth[2].tolist(), abs=0.5)
    assert tracker._scan(seq.frame(CAM, 2), "p", [torch.tensor(truth[2] + 5.0)], False) is None  # on another speaker
    with pytest.raises(ValueError, match="reacquire"):
        TrackerConfig(reacquire=-1)


BLUE, YELLOW = (40, 60, 220), (230, 210, 40)
A, B = (80.0, 60.0), (280.0, 60.0)


def _dressed(faces, shirts, radii=(10, 10), height=288, width=360):
    """A grey RGB frame with a red face disk per person (the red finder sees it) and a shirt under it."""
    image = np.full((height, width, 3), 128, np.uint8)
    v, u = np.mgrid[0:height, 0:width]
    for (cu, cv), shirt, r in zip(faces, shirts, radii):
        image[(np.abs(u - cu) <= 14) & (v >= cv + 11) & (v <= cv + 80)] = shirt
        image[(u - cu) ** 2 + (v - cv) ** 2 <= r**2] = (230, 40, 40)
    return image


def _two_dressed(rig, margin, faces=(A, B), **changes):
    """The red finder tracking a (blue shirt) and b (yellow shirt), 20 px faces, with `colour_margin`."""
    config = TrackerConfig(observer="stnet", depth="dkmax", colour_margin=margin, **changes)
    tracker = StreamingTracker(_red_finder(), rig, CAM, DEPTHS, config)
    image = _dressed(faces, (BLUE, YELLOW))
    for name, (u, v) in zip("ab", faces):
        tracker.add_speaker(name, image, (u - 10, v - 10, 20, 20))
    return tracker, image


def test_clothes_tell_two_speakers_apart(rig):
    """Each speaker's clothing reference is taken under its face; at a place, the clothes fit the one who
    wears them."""
    tracker, image = _two_dressed(rig, 0.2)
    assert tracker._take_colours(image)
    assert tracker._colour_fit(image, "a", torch.tensor(A)) == pytest.approx((1.0, 0.0))  # blue, yellow: disjoint
    assert tracker._colour_fit(image, "a", torch.tensor(B)) == pytest.approx((0.0, 1.0))  # on b's clothes: stray
    assert tracker._colour_fit(None, "a", torch.tensor(A)) is None
    assert not _two_dressed(rig, 0.0)[0]._take_colours(image)  # off
    alone = StreamingTracker(_red_finder(), rig, CAM, DEPTHS, tracker.config)
    alone.add_speaker("a", image, (A[0] - 10, A[1] - 10, 20, 20))
    assert not alone._take_colours(image)  # one speaker: nobody to tell apart
    with pytest.raises(ValueError, match="colour_margin"):
        TrackerConfig(colour_margin=1.0)


def test_a_clothing_reference_waits_for_clothes_in_view_and_clear_of_others(rig):
    low = (280.0, 250.0)  # b's clothes box would leave the image at the bottom
    tracker, image = _two_dressed(rig, 0.2, faces=(A, low))
    tracker._take_colours(image)
    assert tracker.speakers["a"].colour is not None and tracker.speakers["b"].colour is None
    tracker.speakers["b"].centre = B
    tracker._take_colours(_dressed((A, B), (BLUE, YELLOW)))
    assert tracker.speakers["b"].colour is not None
    near, image = _two_dressed(rig, 0.2, faces=(A, (A[0] + 30, A[1])))  # 1.5 face sides apart
    near._take_colours(image)
    assert all(s.colour is None for s in near.speakers.values())


def test_a_scan_by_clothes_finds_the_speaker_where_another_face_matches_better(rig):
    """The red finder scores b's larger face higher; by its clothes a is found at its own place, and not
    at all where its place is taken or only its shirt's colour is there, without a face."""
    tracker, _ = _two_dressed(rig, 0.2)
    tracker._take_colours(_dressed((A, B), (BLUE, YELLOW)))
    image = _dressed((A, B), (BLUE, YELLOW), radii=(10, 12))
    assert tracker._scan(image, "a", [], False).tolist() == pytest.approx(list(B), abs=0.5)  # no colours
    assert tracker._scan(image, "a", [], True).tolist() == pytest.approx(list(A), abs=0.5)
    assert tracker._scan(image, "a", [torch.tensor(A)], True) is None  # a's place is another speaker's
    faint = _dressed((A, B), (BLUE, YELLOW), radii=(2, 12))  # a's face: 13 red pixels, below the finder's 20
    assert tracker._scan(faint, "a", [], False).tolist() == pytest.approx(list(B), abs=0.5)
    assert tracker._scan(faint, "a", [], True).tolist() == pytest.approx(list(A), abs=0.5)
    twins, _ = _two_dressed(rig, 0.2)  # both in blue: the clothes cannot tell, the template does
    twin_image = _dressed((A, B), (BLUE, BLUE), radii=(10, 12))
    twins._take_colours(twin_image)
    assert twins._distinct("a") is None and twins._colour_fit(twin_image, "a", torch.tensor(B)) is None
    assert twins._scan(twin_image, "a", [], True).tolist() == pytest.approx(list(B), abs=0.5)
    shirt_only = _dressed((B,), (YELLOW,), radii=(12,))
    shirt_only[120:200, 60:100] = BLUE  # blue furniture, no face
    assert tracker._scan(shirt_only, "a", [], True) is None


def test_a_speaker_whose_place_wears_another_speakers_clothes_strays(rig):
    tracker, image = _two_dressed(rig, 0.2, reacquire=1)
    tracker.push_frame(image, 0.4)  # takes both references
    swapped = _dressed((A,), (YELLOW,))
    swapped[:200, :160][np.all(swapped[:200, :160] == 128, axis=-1)] = YELLOW  # a's whole crop in b's colour
    out = {e.speaker: _tags(e.state) for e in tracker.push_frame(swapped, 0.44)}
    assert "stray" in out["a"] and "reacquire" not in out["a"]  # no blue clothes anywhere to go to
    assert "stray" not in out["b"]
    assert tracker.speakers["a"].lost == 1


def test_box_outside_the_image_is_refused(model, rig, seq):
    tracker = StreamingTracker(model, rig, CAM, DEPTHS)
    with pytest.raises(ValueError, match="box"):
        tracker.add_speaker("p", seq.frame(CAM, 0), (400, 10, 20, 20))
    with pytest.raises(ValueError, match="image"):
        tracker.add_speaker("p", np.zeros((10, 10, 3), np.uint8), (0, 0, 5, 5))
    with pytest.raises(RuntimeError, match="add_speaker"):
        tracker.push_frame(seq.frame(CAM, 0), 0.4)


def test_decide():
    c = TrackerConfig()
    assert [decide(q, c) for q in (0.99, 0.98, 0.97, 0.94, 0.5)] == ["update", "update", "track", "reset", "reset"]
    with pytest.raises(ValueError, match="theta"):
        TrackerConfig(theta1=0.9, theta2=0.95)


def _stubbed(model: STNet, q: float) -> STNet:
    stub = STNet(model.config)
    stub.load_state_dict(model.state_dict())
    stub.quality = ConstantQuality(q)
    return stub


@pytest.mark.parametrize(("q", "action"), [(0.99, "update"), (0.5, "reset"), (0.96, None)])
def test_update_and_reset_for_mot(model, seq, rig, q, action):
    tracker = StreamingTracker(_stubbed(model, q), rig, CAM, DEPTHS)
    for s, (_, box) in initial_boxes(seq, CAM).items():
        tracker.add_speaker(s, seq.frame(CAM, 0), box)
    tracker.push_audio(seq.audio.read(0, int(seq.times[1] * FS)))
    estimates = tracker.push_frame(seq.frame(CAM, 1), float(seq.times[1]))
    for e in estimates:
        state = tracker.speakers[e.speaker]
        assert (action in _tags(e.state)) if action else _tags(e.state) - {"no-depth"} <= {"track", "no-face"}
        changed = not torch.equal(state.template, state.initial)
        assert changed == (action == "update")
        if action != "reset" or "no-face" in _tags(e.state):
            assert state.centre == (e.u, e.v)


def test_reset_moves_the_next_crop_to_the_observation(model, seq, rig):
    stub = _stubbed(model, 0.5)
    stub.config = dataclasses.replace(stub.config, theta_v=None)  # O_t always present
    for moves in (False, True):
        tracker = StreamingTracker(stub, rig, CAM, DEPTHS, TrackerConfig(update_reset="on", reset_moves_output=moves))
        tracker.add_speaker("p", seq.frame(CAM, 0), tuple(seq.truth(CAM)["person1"].face_box[0]))
        tracker.push_audio(seq.audio.read(0, int(seq.times[1] * FS)))
        e = tracker.push_frame(seq.frame(CAM, 1), float(seq.times[1]))[0]
        assert _tags(e.state) == {"reset"}
        assert ((e.u, e.v) == tracker.speakers["p"].centre) == moves


def test_sot_default_applies_no_update(model, seq, rig):
    t = track_sequence(_stubbed(model, 0.99), seq, CAM, init_boxes={"p": (136, 106, 28, 28)}, depths=DEPTHS,
                       progress=False)[0]
    assert not any(_tags(s) & {"update", "reset"} for s in t.state)
    on = track_sequence(_stubbed(model, 0.99), seq, CAM, init_boxes={"p": (136, 106, 28, 28)}, depths=DEPTHS,
                        config=TrackerConfig(update_reset="on"), progress=False)[0]
    assert all("update" in _tags(s) for s in on.state)


def test_no_face_falls_back_to_the_search_box(model, seq, rig):
    blind = _stubbed(model, 0.96)
    blind.config = dataclasses.replace(blind.config, theta_v=1e9)  # O_t never found
    own = TrackerConfig(observer="stnet")  # without an external observer's box either
    t = track_sequence(blind, seq, CAM, depths=DEPTHS, config=own, progress=False)[0]
    assert all("no-face" in _tags(s) for s in t.state) and np.isfinite(t.xyz).all()


def test_default_depths(seq, rig):
    torch.testing.assert_close(default_depths(seq, CAM), avgeom.load_rig("av16.3").depths("seq24", CAM))
