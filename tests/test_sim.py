"""The synthetic scene generator: determinism, exact ground truth, lens distortion in the renderer,
physically right audio (anechoic GCC-PHAT at the geometric delays), and speech-like voices."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from stnet.data.av163 import read_av163_sequence
from stnet.sim import SCENARIOS, SPLITS, make_scene, simulate
from stnet.sim.activity import SILENT, SpeechActivity, conversation
from stnet.sim.audio import Acoustics, Talker, diffuse_tail, early_rirs, room_model, simulate_audio, sub_sources
from stnet.sim.body import PARTS, body, mouth
from stnet.sim.cli import add_simulate_parser, run_simulate
from stnet.sim.geometry import ray_ellipsoid
from stnet.sim.motion import Trajectory
from stnet.sim.pipeline import VideoJob
from stnet.sim.render import CameraRenderer, PersonState, exposure_at, pixel_rays
from stnet.sim.scene import room_box_for
from stnet.sim.truth import ground_truth
from stnet.sim.voice import SPEECH_RMS, speech
from tests._scenes import folder_digest

FS = 16000
C = 340.0


def _gcc_phat(frames: np.ndarray, i: int, j: int, max_lag: int) -> np.ndarray:
    """GCC-PHAT of channels i, j of windowed frames (T, M, N) -> (T, 2 max_lag + 1), index k = lag k - max_lag."""
    n = frames.shape[-1]
    X = np.fft.rfft(frames, 2 * n, axis=-1)
    cross = X[:, i] * np.conj(X[:, j])
    g = np.fft.irfft(cross / np.maximum(np.abs(cross), 1e-20), 2 * n, axis=-1)
    return np.concatenate([g[:, -max_lag:], g[:, :max_lag + 1]], axis=1)


def _frames(audio: np.ndarray, size: int = 640, hop: int = 320) -> tuple[np.ndarray, np.ndarray]:
    """Hamming-windowed frames (T, M, size) and their centre times (T,) s."""
    starts = np.arange(0, audio.shape[1] - size, hop)
    frames = np.stack([audio[:, s:s + size] for s in starts]) * np.hamming(size)
    return frames, (starts + size / 2) / FS


def _talker(signal: np.ndarray, position: np.ndarray | callable, activity: SpeechActivity):
    track = position if callable(position) else (lambda t: np.broadcast_to(position, (len(t), 3)).copy())
    return signal, track, activity.active(np.arange(len(signal)) / FS)


# --- determinism, storage, command line ---------------------------------------------------------------------


def test_same_seed_same_bytes_and_readable(tmp_path, rig):
    a = simulate("mot-occlude", 3, tmp_path / "a", 0.6, cameras=["cam2"], workers=1, progress=False)
    b = simulate("mot-occlude", 3, tmp_path / "b", 0.6, cameras=["cam2"], workers=2, progress=False)
    c = simulate("mot-occlude", 4, tmp_path / "c", 0.6, cameras=["cam2"], workers=1, progress=False)
    assert folder_digest(a) == folder_digest(b), "the worker count changed the output"
    assert folder_digest(a) != folder_digest(c)
    seq = read_av163_sequence(a)
    assert seq.num_frames("cam2") == 15 and seq.audio.num_channels == 16 and seq.audio.fs == FS
    camera = rig.cameras["cam2"]
    for gt in seq.truth("cam2").values():  # what was written is self-consistent to 1e-3 px
        np.testing.assert_allclose(camera.project(gt.mouth3d), gt.mouth2d, atol=1e-3)
    assert json.loads(next(a.glob("*_simulation.json")).read_text())["scenario"] == "mot-occlude"


def test_video_offset_is_stored(tmp_path, rig):
    """A camera whose video starts 3 frames after the audio: its frame times and truth follow."""
    path = simulate("sot-sit", 1, tmp_path, 0.4, cameras=["cam1", "cam3"], video_offsets={"cam3": 3}, rt60=0.0,
                    workers=1, progress=False)
    seq = read_av163_sequence(path)
    np.testing.assert_allclose(seq.frame_times("cam1"), np.arange(10) / 25)
    np.testing.assert_allclose(seq.frame_times("cam3"), np.arange(3, 10) / 25)
    np.testing.assert_array_equal(seq.truth("cam3")["person1"].mouth3d, seq.truth("cam1")["person1"].mouth3d[3:])
    with pytest.raises(ValueError, match="video_offsets"):
        simulate("sot-sit", 1, tmp_path, 0.4, cameras=["cam1"], video_offsets={"cam2": 1}, progress=False)


def test_cli_list_and_simulate(tmp_path, capsys):
    import argparse

    parser = argparse.ArgumentParser(prog="stnet")
    add_simulate_parser(parser.add_subparsers())
    assert run_simulate(parser.parse_args(["simulate", "--list", "--json"])) == 0
    listed = json.loads(capsys.readouterr().out)
    assert set(listed["scenarios"]) == set(SCENARIOS) and set(listed["splits"]) == set(SPLITS)
    args = parser.parse_args(["simulate", "sot-sit", "--seed", "2", "--out", str(tmp_path), "--duration", "0.4",
                              "--cameras", "cam1", "--rt60", "0", "--workers", "1", "--json"])
    assert run_simulate(args) == 0
    summary = json.loads(capsys.readouterr().out)
    (only,) = summary["sequences"]
    assert Path(only["path"]) == tmp_path / "sot-sit-s2" and only["seed"] == 2 and "person1" in only["people"]
    assert run_simulate(parser.parse_args(["simulate", "nonsense", "--out", str(tmp_path)])) == 2
    assert run_simulate(args) == 1  # the folder exists and --overwrite was not given


# --- scenes and ground truth --------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_scenarios_build_inside_the_room(name, rig):
    scene = make_scene(name, 11, 12.0, rig)
    expected = {"sot-sit": 1, "sot-stand": 1, "sot-walk": 1, "sot2-silent-second": 2, "mot-sit": 2, "mot-stand": 2,
                "mot-cross": 2, "mot-occlude": 2, "mot-three": 3}[name]
    assert len(scene.people) == expected
    t = np.arange(0, 12.0, 0.1)
    lo, hi = (b.numpy() for b in rig.source_box)
    for p in scene.people:
        m = mouth(body(p, t, scene.room.floor_z))
        assert ((m > lo) & (m < hi)).all(), f"{p.id}'s mouth leaves the room mask"
        assert (m[:, 2] > 0.25).all() and (m[:, 2] < 1.3).all()
    tops = {p.appearance.top for p in scene.people}
    assert len(tops) == len(scene.people), "people must look different"
    if name == "sot2-silent-second":
        assert scene.people[1].speech.total == 0 and scene.people[0].speech.total > 5


def test_the_simulated_room_is_the_acoustics_shoebox(rig):
    """One AV16.3 room: the scene simulator's box for the rig is the rig file's room (`Rig.room_box`),
    which holds every camera inside it."""
    lo, hi, table_z = room_box_for(rig)
    np.testing.assert_array_equal(lo, rig.room_box[0].numpy())
    np.testing.assert_array_equal(hi, rig.room_box[1].numpy())
    centres = np.stack([c.center.numpy() for c in rig.cameras.values()])
    assert ((centres > lo) & (centres < hi)).all()
    assert table_z == 0.0


def test_walker_leaves_and_reenters_the_views(rig):
    scene = make_scene("sot-walk", 0, 15.0, rig)
    truth = ground_truth(scene, {cam: np.arange(375) for cam in rig.cameras})
    for gt in (persons["person1"] for persons in truth.values()):
        assert gt.visible[0] and gt.visible[-1] and not gt.visible.all()


def test_conversations_overlap_and_pause():
    rng = np.random.default_rng(0)
    a, b = conversation(rng, 60.0, 2)
    both = a.active(np.arange(0, 60, 0.01)) & b.active(np.arange(0, 60, 0.01))
    neither = ~a.active(np.arange(0, 60, 0.01)) & ~b.active(np.arange(0, 60, 0.01))
    assert 0.01 < both.mean() < 0.3 and neither.mean() > 0.05


def test_track_holds_ends_and_never_overshoots():
    track = Trajectory(np.array([0.0, 1.0, 2.0, 3.0]), np.array([[0.0], [1.0], [1.0], [-1.0]]))
    t = np.linspace(-1, 4, 501)
    v = track(t)[:, 0]
    assert v.max() <= 1.0 + 1e-12 and v.min() >= -1.0 - 1e-12
    assert v[0] == 0.0 and v[-1] == -1.0 and np.allclose(track(1.5), 1.0)


def test_ground_truth_is_consistent(rig):
    scene = make_scene("mot-occlude", 5, 10.0, rig)
    frames = {cam: np.arange(250) for cam in rig.cameras}
    truth = ground_truth(scene, frames)
    for cam, persons in truth.items():
        camera = rig.cameras[cam]
        for gt in persons.values():
            np.testing.assert_allclose(camera.project(gt.mouth3d), gt.mouth2d, atol=1e-9)
            x, y, w, h = gt.face_box.T
            u, v = gt.mouth2d.T
            assert ((u >= x) & (u <= x + w) & (v >= y) & (v <= y + h)).all(), "face box must contain the mouth"
            assert (w > 3).all() and (h > w).all(), "a head is taller than wide"
            assert not (gt.visible & ~camera.is_visible(gt.mouth3d)).any(), "visible mouths are in the image"
    np.testing.assert_array_equal(truth["cam1"]["person1"].mouth3d, truth["cam3"]["person1"].mouth3d)
    hidden = sum(int((camera_in & ~gt.visible).sum()) for cam, persons in truth.items() for gt in persons.values()
                 for camera_in in [rig.cameras[cam].is_visible(gt.mouth3d)])
    assert hidden > 10, "the walker should hide the standing person now and then"


def test_visibility_and_face_box_match_the_render(rig):
    """Where the ground truth says a mouth is hidden, the render shows someone else at that pixel; where
    visible, the person themself (within a pixel: in profile the mouth is on the head's outline); the
    face box is the rendered head's extent."""
    scene = make_scene("mot-occlude", 5, 10.0, rig)
    cam = "cam2"
    numbers = np.arange(0, 250, 5)
    truth = ground_truth(scene, {cam: numbers})[cam]
    renderer = CameraRenderer(rig.cameras[cam], scene.room)
    agree = checked = 0
    for k, n in enumerate(numbers):
        t = n / scene.fps
        people = [PersonState(b.center[0], b.axes[0], p.appearance, 0.0)
                  for p in scene.people for b in [body(p, np.array([t]), scene.room.floor_z)]]
        _, ids = renderer.draw(people, exposure_at(scene.room, t))
        for i, gt in enumerate(truth.values()):
            if not rig.cameras[cam].is_visible(gt.mouth3d[k]):
                continue
            u, v = np.rint(gt.mouth2d[k]).astype(int)
            near = ids[max(v - 1, 0):v + 2, max(u - 1, 0):u + 2] // len(PARTS)  # the mouth may sit on the outline
            hidden_by_other = ids[v, u] >= 0 and ids[v, u] // len(PARTS) != i
            checked += 1
            agree += bool((near == i).any() and not hidden_by_other) if gt.visible[k] else hidden_by_other
            head = np.argwhere(ids == i * len(PARTS))
            if gt.visible[k] and len(head) > 50:
                x, y, w, h = gt.face_box[k]
                assert head[:, 1].min() >= np.floor(x) - 1 and head[:, 1].max() <= np.ceil(x + w) + 1
                assert head[:, 0].min() >= np.floor(y) - 1 and head[:, 0].max() <= np.ceil(y + h) + 1
    assert checked > 40 and agree / checked > 0.95


# --- rendering ---------------------------------------------------------------------------------------------


def test_rays_carry_the_lens_distortion(rig):
    """A small ball near the image corner renders where Camera.project puts its centre (to 0.5 px), far
    from where a distortion-free pinhole would."""
    camera = rig.cameras["cam1"]
    rays = pixel_rays(camera)
    for uv in ([18.0, 22.0], [340.0, 270.0], [180.0, 144.0]):
        centre = camera.backproject(np.array(uv), np.array(3.0))
        s = ray_ellipsoid(camera.center.numpy(), rays, centre, 0.03 * np.eye(3))
        v, u = np.nonzero(np.isfinite(s))
        assert len(u) > 25
        np.testing.assert_allclose([u.mean(), v.mean()], camera.project(centre), atol=0.5)
    K = camera.K.numpy()
    corner = camera.backproject(np.array([18.0, 22.0]), np.array(3.0))
    xc = camera.extrinsic.numpy() @ np.append(corner, 1.0)
    pinhole = K[:2, :2] @ (xc[:2] / xc[2]) + K[:2, 2]
    assert np.linalg.norm(pinhole - [18.0, 22.0]) > 10, "the corner should be far from its pinhole position"


def test_frames_are_lit_noisy_and_blurred(rig):
    scene = make_scene("mot-cross", 2, 6.0, rig)
    closed = np.zeros((len(scene.people), 150))
    sharp = VideoJob.build(scene, ["cam1"], closed, 0.0).frames("cam1", [75, 76])
    blurred = VideoJob.build(scene, ["cam1"], closed, 0.02).frames("cam1", [75, 76])
    assert sharp[0].dtype == np.uint8 and sharp[0].shape == (288, 360, 3)
    noise = sharp[0].astype(int) - sharp[1].astype(int)
    assert 1.0 < noise[:40, :40].std() < 8.0, "sensor noise differs frame to frame"
    edges = lambda img: np.abs(np.diff(img.astype(float), axis=1)).mean()  # noqa: E731
    assert edges(blurred[0]) < edges(sharp[0]), "motion blur softens the walkers' edges"
    assert VideoJob.build(scene, ["cam1"], closed, 0.02).frames("cam1", [75])[0].tobytes() == blurred[0].tobytes()


# --- audio -------------------------------------------------------------------------------------------------


def _lag_errors(audio, times, mouth_at, active, mics, pairs, dry):
    frames, centres = _frames(audio)
    energy = np.array([np.mean(dry[int(t * FS) - 320:int(t * FS) + 320] ** 2) for t in centres])
    keep = active(centres) & (energy > 0.5 * SPEECH_RMS**2)
    p = mouth_at(centres[keep])
    errors = []
    for i, j in pairs:
        lag = np.argmax(_gcc_phat(frames[keep], i, j, 50), axis=1) - 50
        tau = (np.linalg.norm(p - mics[i], axis=1) - np.linalg.norm(p - mics[j], axis=1)) / C * FS
        errors.append(np.abs(lag - tau))
    return np.concatenate(errors)


PAIRS = [(0, 4), (2, 6), (0, 8), (3, 12), (7, 15), (1, 10), (5, 13)]


def test_anechoic_gcc_peaks_at_the_geometric_delay(rig):
    """Seated and walking talkers in an anechoic room: each pair's GCC-PHAT peak is at the mouth's
    TDOA (±1 sample) in voiced frames."""
    scene = make_scene("sot-walk", 6, 6.0, rig)
    person = scene.people[0]
    dry = speech(person.speech, 6.0, FS, person.f0, np.random.default_rng(0))
    mics = rig.mics.positions.numpy()
    lo, hi = scene.room.lo, scene.room.hi
    acoustics = Acoustics(rt60=0.0, snr_db=40.0)
    walking = lambda t: mouth(body(person, t, scene.room.floor_z))  # noqa: E731
    seated = lambda t: np.tile([1.0, 0.3, 0.4], (len(t), 1))  # noqa: E731
    for mouth_at in (walking, seated):
        audio = simulate_audio([_talker(dry, mouth_at, person.speech)], lo, hi, mics, FS, acoustics,
                               np.random.default_rng(1))
        errors = _lag_errors(audio, None, mouth_at, person.speech.active, mics, PAIRS, dry)
        assert len(errors) > 100 and np.mean(errors <= 1.0) > 0.95


def test_two_speakers_show_both_delays(rig):
    mics = rig.mics.positions.numpy()
    lo, hi = make_scene("mot-sit", 1, 1.0, rig).room.lo, make_scene("mot-sit", 1, 1.0, rig).room.hi
    both = SpeechActivity(np.array([[0.2, 2.8]]))
    a, b = np.array([1.0, -0.9, 0.4]), np.array([0.9, 1.1, 0.45])
    rng = np.random.default_rng(3)
    talkers = [_talker(speech(both, 3.0, FS, f0, rng), p, both) for f0, p in ((110.0, a), (210.0, b))]
    audio = simulate_audio(talkers, lo, hi, mics, FS, Acoustics(rt60=0.0, snr_db=40.0), rng)
    frames, centres = _frames(audio)
    frames = frames[(centres > 0.3) & (centres < 2.7)]
    found = 0
    for i, j in [(0, 8), (3, 12), (7, 15), (1, 10), (2, 14)]:
        g = _gcc_phat(frames, i, j, 50).mean(axis=0)
        peaks = [k for k in range(1, 100) if g[k] >= g[k - 1] and g[k] >= g[k + 1]]
        top = sorted(peaks, key=lambda k: -g[k])[:2]
        taus = [(np.linalg.norm(p - mics[i]) - np.linalg.norm(p - mics[j])) / C * FS + 50 for p in (a, b)]
        found += all(min(abs(k - tau) for k in top) <= 1.0 for tau in taus)
    assert found >= 4


def test_silent_person_adds_nothing(rig):
    mics = rig.mics.positions.numpy()
    scene = make_scene("sot2-silent-second", 2, 3.0, rig)
    talker, silent = scene.people
    assert not np.any(speech(silent.speech, 3.0, FS, silent.f0, np.random.default_rng(0)))
    dry = speech(talker.speech, 3.0, FS, talker.f0, np.random.default_rng(0))
    zero = np.zeros_like(dry)
    assert sub_sources(zero, FS, lambda t: np.zeros((len(t), 3)), 0.05, 0.5) == []
    one = simulate_audio([_talker(dry, np.array([1.0, 0.0, 0.4]), talker.speech)], scene.room.lo, scene.room.hi,
                         mics, FS, Acoustics(), np.random.default_rng(5))
    two = simulate_audio([_talker(dry, np.array([1.0, 0.0, 0.4]), talker.speech),
                          _talker(zero, np.array([1.0, 0.8, 0.4]), SILENT)], scene.room.lo, scene.room.hi,
                         mics, FS, Acoustics(), np.random.default_rng(5))
    np.testing.assert_array_equal(one, two)


def test_directional_mouth_scales_each_path_by_its_pattern(rig):
    """Anechoic: a mouth facing away reaches each microphone scaled by the cardioid-family gain
    p + (1 - p) cos theta towards it, relative to one facing the arrays; p = 1 is the plain source."""
    scene = make_scene("sot-sit", 1, 1.0, rig)
    mics = rig.mics.positions.numpy()
    model = room_model(scene.room.lo, scene.room.hi, mics, FS, Acoustics(rt60=0.0))
    mouth_at = np.array([1.0, 0.3, 0.4])
    towards = mics.mean(0) - mouth_at
    towards /= np.linalg.norm(towards)
    here = (mouth_at - scene.room.lo)[None]
    p = 0.6
    front, back = (early_rirs(model, here, f[None], p)[0] for f in (towards, -towards))
    to_mic = (mics - mouth_at) / np.linalg.norm(mics - mouth_at, axis=1, keepdims=True)
    gain_front, gain_back = p + (1 - p) * (to_mic @ towards), p - (1 - p) * (to_mic @ towards)
    np.testing.assert_allclose(back, front * (gain_back / gain_front)[:, None], atol=1e-6 * np.abs(front).max())
    plain = early_rirs(model, here)[0]
    np.testing.assert_array_equal(early_rirs(model, here, towards[None], 1.0)[0], plain)
    np.testing.assert_allclose(front, plain * gain_front[:, None], atol=1e-6 * np.abs(plain).max())


def test_directivity_settings_and_tail_power():
    """The tail carries the pattern's mean power over the sphere (quadrature over the polar angle);
    bad settings name their field; omnidirectional talkers ignore a facing track, byte for byte."""
    theta = np.linspace(0, np.pi, 20001)
    for p in (0.5, 0.6, 0.8, 1.0):
        g2 = (p + (1 - p) * np.cos(theta)) ** 2
        mean_power = np.trapezoid(g2 * np.sin(theta), theta) / 2
        assert Acoustics(directivity=p).tail_gain() == pytest.approx(np.sqrt(mean_power), rel=1e-6)
    for bad in (0.3, 1.2, float("nan")):
        with pytest.raises(ValueError, match="directivity"):
            Acoustics(directivity=bad)
    with pytest.raises(ValueError, match="max_order, step, max_hop"):
        Acoustics(step=0.0)
    rng = np.random.default_rng(0)
    dry = rng.standard_normal(FS).astype(np.float32) * 0.1
    lo, hi = np.array([-1.8, -7.2, -0.75]), np.array([1.8, 2.1, 1.65])
    mics = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.2, 0.0]])
    still = lambda t: np.tile([1.0, 0.3, 0.4], (len(t), 1))  # noqa: E731
    spin = lambda t: np.stack([np.cos(3 * t), np.sin(3 * t), 0 * t], -1)  # noqa: E731
    active = np.ones(FS, dtype=bool)
    one = simulate_audio([Talker(dry, still, active)], lo, hi, mics, FS, Acoustics(), np.random.default_rng(1))
    two = simulate_audio([Talker(dry, still, active, spin)], lo, hi, mics, FS, Acoustics(), np.random.default_rng(1))
    np.testing.assert_array_equal(one, two)
    with pytest.raises(ValueError, match="facing_at"):
        simulate_audio([Talker(dry, still, active)], lo, hi, mics, FS, Acoustics(directivity=0.6), rng)
    pieces = sub_sources(dry, FS, still, 0.05, 0.5, facing_at=spin, turn=np.radians(10))
    faces = np.stack([q.facing for q in pieces])
    assert np.degrees(np.arccos(np.clip(np.sum(faces[1:] * faces[:-1], 1), -1, 1))).max() <= 10 + 1e-6
    assert len(pieces) > len(sub_sources(dry, FS, still, 0.05, 0.5)) + 10


def test_moving_source_pieces_sum_to_the_signal():
    rng = np.random.default_rng(0)
    x = rng.standard_normal(3 * FS).astype(np.float32)
    walk = lambda t: np.stack([np.ones_like(t), -1 + 1.2 * t, 0.5 * np.ones_like(t)], -1)  # noqa: E731
    pieces = sub_sources(x, FS, walk, 0.05, 0.5)
    total = np.zeros(len(x))
    for p in pieces:
        total[p.start:p.start + len(p.signal)] += p.signal
    np.testing.assert_allclose(total, x, atol=1e-5)
    steps = np.linalg.norm(np.diff([p.position for p in pieces], axis=0), axis=1)
    assert steps.max() <= 0.05 and len(pieces) > 60


def test_late_tail_decays_at_the_requested_rt60(rig):
    scene = make_scene("sot-sit", 1, 1.0, rig)
    for rt60 in (0.3, 0.6):
        model = room_model(scene.room.lo, scene.room.hi, rig.mics.positions.numpy(), FS, Acoustics(rt60=rt60))
        start, tail = diffuse_tail(model, rt60, np.random.default_rng(0))
        t = (start + np.arange(tail.shape[1])) / FS
        window = (t > t[0] + 0.03) & (t < t[0] + 0.5 * rt60)
        slope = np.polyfit(t[window], 10 * np.log10(np.mean(tail[:, window] ** 2, axis=0) + 1e-30), 1)[0]
        assert abs(-60 / slope - rt60) < 0.1 * rt60
        assert abs(np.corrcoef(tail[0], tail[1])[0, 1]) > 0.1, "neighbouring mics share the low frequencies"


# --- voices -----------------------------------------------------------------------------------------------


def test_procedural_voice_is_speech_like():
    act = SpeechActivity(np.array([[0.5, 4.0], [4.6, 7.5]]))
    x = speech(act, 8.0, FS, 120.0, np.random.default_rng(0))
    on = act.active(np.arange(len(x)) / FS)
    assert x.dtype == np.float32 and not np.any(x[~on])
    assert np.sqrt(np.mean(x[on] ** 2)) == pytest.approx(SPEECH_RMS, rel=1e-4)
    spectrum = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(len(x), 1 / FS)
    assert spectrum[(f > 100) & (f < 4000)].sum() / spectrum.sum() > 0.9
    frames = x[: len(x) // 320 * 320].reshape(-1, 320)
    energy = np.mean(frames**2, axis=1)[on[::320][: len(frames)]]
    assert 0.08 < np.mean(energy < 0.02 * energy.mean()) < 0.5, "pauses between words"
    loud = frames[np.argmax(np.mean(frames**2, axis=1))].astype(float)
    ac = np.correlate(loud, loud, "full")[len(loud) - 1:]
    period = np.argmax(ac[FS // 300:FS // 70]) + FS // 300
    assert 0.8 * 120 < FS / period < 1.3 * 120, "voiced frames are periodic at the pitch (with intonation)"


def test_recorded_voice_is_resampled_and_looped(tmp_path):
    t = np.arange(int(0.8 * 22050)) / 22050
    sf.write(tmp_path / "tone.wav", np.stack([np.sin(2 * np.pi * 1000 * t)] * 2, axis=1), 22050)
    act = SpeechActivity(np.array([[0.1, 1.6]]))
    x = speech(act, 2.0, FS, 120.0, np.random.default_rng(0), voice=str(tmp_path / "tone.wav"))
    seg = x[int(0.2 * FS):int(1.5 * FS)]
    f = np.fft.rfftfreq(len(seg), 1 / FS)
    assert f[np.argmax(np.abs(np.fft.rfft(seg)))] == pytest.approx(1000, abs=2)
    with pytest.raises(ValueError, match="not a readable sound file"):
        speech(act, 2.0, FS, 120.0, np.random.default_rng(0), voice=str(tmp_path / "missing.wav"))


@pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng is not installed")
def test_espeak_voice_fills_the_spurts():
    act = SpeechActivity(np.array([[0.2, 2.5]]))
    x = speech(act, 3.0, FS, 200.0, np.random.default_rng(0), voice="espeak")
    on = act.active(np.arange(len(x)) / FS)
    assert not np.any(x[~on]) and np.sqrt(np.mean(x[on] ** 2)) == pytest.approx(SPEECH_RMS, rel=1e-4)


# --- the benchmark split -----------------------------------------------------------------------------------


def test_split_is_written_down():
    train, test = SPLITS["av16.3-sim:train"], SPLITS["av16.3-sim:test"]
    assert len(train) == 12 and len(test) == 6
    assert not {s.seed for s in train} & {s.seed for s in test}
    assert all(s.scenario in SCENARIOS and 8 <= s.duration <= 20 and not s.conditions for s in train + test)
    assert {s.scenario for s in test} >= {"sot-sit", "sot-walk", "mot-cross", "mot-occlude", "mot-three"}
