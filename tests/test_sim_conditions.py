"""Simulator conditions: each is seeded and composable, does what it says in exactly the frames its labels
name (per camera and person), and the labels file round-trips."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from stnet.data.files import DataFormatError
from stnet.sim import make_scene, read_conditions, simulate
from stnet.sim.audio import Acoustics
from stnet.sim.body import body, face_direction, mouth
from stnet.sim.cli import add_simulate_parser, run_simulate
from stnet.sim.conditions import AWAY_GAIN, CONDITIONS, MOUTH_DIRECTIVITY, apply_conditions, condition_labels
from stnet.sim.effects import boxes_at, shake_rotation, turned_points
from stnet.sim.labels import format_conditions, parse_conditions
from stnet.sim.pipeline import VideoJob, _audio, _dry_speech
from stnet.sim.render import CameraRenderer, PersonState, exposure_at
from stnet.sim.splits import SPLITS
from stnet.sim.truth import ground_truth
from stnet.sim.voice import speech
from tests._scenes import folder_digest

FS = 16000


def _labelled(scene, cams=None):
    """Frame numbers, ground truth and labels of every frame of `scene` on `cams`."""
    n = round(scene.duration * scene.fps)
    frames = {c: np.arange(n) for c in (cams or scene.rig.cameras)}
    truth = ground_truth(scene, frames)
    return frames, truth, condition_labels(scene, frames, truth)


def _states(scene, job: VideoJob, n: int, only: tuple[int, ...] | None = None) -> list[PersonState]:
    keep = range(len(scene.people)) if only is None else only
    return [PersonState(job.bodies[k].center[n], job.bodies[k].axes[n], scene.people[k].appearance, 0.0)
            for k in keep]


# --- labels file ---------------------------------------------------------------------------------------------


def test_labels_round_trip_and_errors(tmp_path):
    scene = make_scene("sot-sit", 3, 4.0, conditions="dark")
    labels = _labelled(scene, ["cam2"])[2]

    text = format_conditions(labels)
    assert text.splitlines()[0] == "frame,camera,person,condition,modality,phase"
    back = parse_conditions(text)
    assert len(back) == len(labels) > 0 and (back.frame == labels.frame).all() and (back.phase == labels.phase).all()
    (tmp_path / "x_conditions.csv").write_text(text.replace(",vision,", ",sight,", 1))
    with pytest.raises(DataFormatError, match=r"x_conditions.csv, line 2: modality"):
        read_conditions(tmp_path)
    empty = tmp_path / "real"
    empty.mkdir()
    assert len(read_conditions(empty)) == 0


def test_same_seed_same_bytes_with_conditions(tmp_path):
    kw = dict(cameras=["cam3"], progress=False, rt60=0.0, conditions="dark,shake")
    a = simulate("sot-sit", 5, tmp_path / "a", 2.4, workers=1, **kw)
    b = simulate("sot-sit", 5, tmp_path / "b", 2.4, workers=2, **kw)
    c = simulate("sot-sit", 6, tmp_path / "c", 2.4, workers=1, **kw)
    assert folder_digest(a) == folder_digest(b) != folder_digest(c)
    labels = read_conditions(a)
    assert set(labels.conditions) == {"dark", "shake"} and set(labels.camera) == {"cam3"}
    assert json.loads((a / "sot-sit-s5_simulation.json").read_text())["conditions"] == ["dark", "shake"]
    assert (a / "sot-sit-s5_shake.csv").read_text().startswith("frame,camera,rx_rad,ry_rad,rz_rad\n")


def test_conditions_compose_without_changing_each_other():
    base = make_scene("mot-stand", 2, 12.0)
    dark = apply_conditions(base, ["dark"])
    both = apply_conditions(base, ["noise", "dark", "look-alike"])
    assert both.effects.light == dark.effects.light and both.conditions == ("dark", "look-alike", "noise")
    assert make_scene("mot-stand", 2, 12.0, conditions="meeting").conditions == (
        "dark", "interferer", "target-silent", "reverb")
    with pytest.raises(ValueError, match="conditions: unknown 'fog'"):
        make_scene("sot-sit", 1, 4.0, conditions="dark,fog")
    with pytest.raises(ValueError, match="needs at least 2 people"):
        make_scene("sot-sit", 1, 4.0, conditions="target-silent")


# --- vision --------------------------------------------------------------------------------------------------


def test_light_off_frames_are_exactly_the_labelled_ones(rig):
    scene = make_scene("sot-sit", 4, 4.0, rig, conditions="dark")
    frames, _, labels = _labelled(scene, ["cam1"])
    n = len(frames["cam1"])
    job = VideoJob.build(scene, ["cam1"], np.zeros((1, n)), 0.0)
    brightness = np.array([img.mean() for img in job.frames("cam1", list(range(n)))])
    dark = labels.mask("cam1", "dark", "person1", n, ("on",))
    assert 10 < dark.sum() < n - 10
    normal = brightness[~dark].mean()
    assert (brightness[dark] <= 0.1 * normal).all() and (brightness[~dark] > 0.1 * normal).all()
    after = labels.mask("cam1", "dark", "person1", n, ("after",))
    assert after.sum() == min(50, n - np.flatnonzero(dark)[-1] - 1) and not (after & dark).any()


def test_flicker_changes_the_light_only_in_its_window(rig):
    scene = make_scene("sot-stand", 2, 5.0, rig, conditions="flicker")
    frames, _, labels = _labelled(scene, ["cam2"])
    n = len(frames["cam2"])
    on = labels.mask("cam2", "flicker", "person1", n, ("on",))
    edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
    picks = list(range(max(edges[0] - 8, 0), min(edges[1] + 8, n)))  # the window and 8 frames each side
    job = VideoJob.build(scene, ["cam2"], np.zeros((1, n)), 0.0)
    brightness = np.array([img.mean() for img in job.frames("cam2", picks)])
    inside = on[picks]
    jumps = np.abs(np.diff(brightness))
    assert jumps[inside[1:] & inside[:-1]].max() > 0.3 * brightness[~inside].mean()
    assert jumps[~inside[1:] & ~inside[:-1]].max() < 0.05 * brightness[~inside].mean()


def _head_pixels(renderer: CameraRenderer, people, scene, t: float, boxes) -> int:
    _, ids = renderer.draw(people, exposure_at(scene.room, t), boxes)
    return int((ids == 0).sum())  # person 0, part 0: the target's head


def test_object_occludes_the_face_in_the_labelled_frames_per_camera(rig):
    scene = make_scene("sot-sit", 3, 12.0, rig, conditions="occlusion-object")
    frames, truth, labels = _labelled(scene)
    n = len(frames["cam1"])
    job = VideoJob.build(scene, list(rig.cameras), np.zeros((1, n)), 0.0)
    for cam, renderer in job.renderers.items():
        on = labels.mask(cam, "occlusion-object", "person1", n, ("on",))
        assert on.sum() >= 1.5 * scene.fps, f"{cam}: the board covers the face for at least 1.5 s"
        visible = np.flatnonzero(~on & truth[cam]["person1"].visible)
        for k in [*np.flatnonzero(on)[::12], *visible[::60]]:
            t = k / scene.fps
            bare = _head_pixels(renderer, _states(scene, job, k), scene, t, [])
            covered = _head_pixels(renderer, _states(scene, job, k), scene, t, boxes_at(scene, t))
            if on[k]:
                assert covered <= 0.1 * bare, f"{cam} frame {k}: the face shows ({covered} of {bare} px)"
            elif not boxes_at(scene, t):
                assert covered == bare > 0


def test_bystander_hides_the_target_in_the_labelled_frames(rig):
    scene = make_scene("sot-stand", 3104, 12.0, rig, conditions="occlusion-person")
    assert len(scene.people) == 2 and scene.people[1].speech.total == 0
    frames, _, labels = _labelled(scene)
    n = len(frames["cam1"])
    job = VideoJob.build(scene, list(rig.cameras), np.zeros((2, n)), 0.0)
    longest = 0
    for cam, renderer in job.renderers.items():
        on = labels.mask(cam, "occlusion-person", "person1", n, ("on",))
        runs = np.diff(np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0])))[::2]
        longest = max(longest, runs.max() if len(runs) else 0)
        for k in np.flatnonzero(on)[::8]:
            t = k / scene.fps
            alone = _head_pixels(renderer, _states(scene, job, k, (0,)), scene, t, [])
            both = _head_pixels(renderer, _states(scene, job, k), scene, t, [])
            assert both <= 0.1 * alone, f"{cam} frame {k}: {both} of {alone} head pixels show"
    assert longest >= 1.5 * scene.fps


def test_out_of_view_labels_the_frames_outside_the_image(rig):
    scene = make_scene("sot-stand", 4052, 12.0, rig, conditions="out-of-view")
    frames, truth, labels = _labelled(scene)
    for cam in rig.cameras:
        n = len(frames[cam])
        on = labels.mask(cam, "out-of-view", "person1", n, ("on",))
        uv = truth[cam]["person1"].mouth2d
        camera = rig.cameras[cam]
        inside = (uv[:, 0] >= -0.5) & (uv[:, 0] <= camera.width - 0.5) & (uv[:, 1] >= -0.5) \
            & (uv[:, 1] <= camera.height - 0.5)
        np.testing.assert_array_equal(on, ~inside)
        assert on.sum() >= 1.5 * scene.fps and inside[np.flatnonzero(on)[-1] + 1:].any(), f"{cam}: out and back"


def test_shaken_frames_show_the_scene_where_the_ground_truth_says(rig):
    scene = make_scene("sot-sit", 7, 12.0, rig, conditions="shake")
    cam = "cam2"
    camera = rig.cameras[cam]
    frames, truth, labels = _labelled(scene, [cam])
    on = labels.mask(cam, "shake", "person1", len(frames[cam]), ("on",))
    k = int(np.flatnonzero(on)[5])
    turn = shake_rotation(scene, 1, k)
    assert turn is not None and shake_rotation(scene, 1, int(np.flatnonzero(~on)[0])) is None
    m3 = truth[cam]["person1"].mouth3d[k]
    np.testing.assert_allclose(truth[cam]["person1"].mouth2d[k], camera.project(turned_points(camera, turn, m3)))
    assert np.linalg.norm(truth[cam]["person1"].mouth2d[k] - camera.project(m3)) > 0.5
    renderer = CameraRenderer(camera, scene.room)
    dot = np.zeros((3, camera.height, camera.width), np.float32)
    u, v = 200, 150
    dot[:, v - 1:v + 2, u - 1:u + 2] = 1.0
    seen = renderer._turned(dot, turn)[0]
    point = camera.backproject(np.array([float(u), float(v)]), np.array(3.0))
    expected = camera.project(turned_points(camera, turn, point))
    rows, cols = np.mgrid[0:camera.height, 0:camera.width]
    centroid = np.array([(cols * seen).sum(), (rows * seen).sum()]) / seen.sum()
    np.testing.assert_allclose(centroid, expected, atol=0.2)


def test_blur_softens_the_labelled_frames(rig):
    scene = make_scene("sot-sit", 2, 12.0, rig, conditions="blur")
    plain = make_scene("sot-sit", 2, 12.0, rig)
    frames, _, labels = _labelled(scene, ["cam1"])
    on = np.flatnonzero(labels.mask("cam1", "blur", "person1", len(frames["cam1"]), ("on",)))
    edges = lambda img: np.abs(np.diff(img.astype(float), axis=1)).mean()  # noqa: E731
    picks = [int(on[0]), int(on[-1])]
    blurred = VideoJob.build(scene, ["cam1"], np.zeros((1, 300)), 0.0).frames("cam1", picks)
    sharp = VideoJob.build(plain, ["cam1"], np.zeros((1, 300)), 0.0).frames("cam1", picks)
    for b, s in zip(blurred, sharp):
        assert edges(b) < 0.8 * edges(s)


def test_look_alikes_dress_alike_and_are_labelled_when_close(rig):
    scene = make_scene("sot-stand", 3103, 12.0, rig, conditions="look-alike")
    target, twin = scene.people
    assert target.appearance == twin.appearance and target.height == twin.height and twin.speech.total == 0
    frames, truth, labels = _labelled(scene)
    n = len(frames["cam3"])
    close = labels.mask("cam3", "look-alike", "person1", n, ("on",))
    np.testing.assert_array_equal(close, labels.mask("cam3", "look-alike", "person2", n, ("on",)))
    box = [truth["cam3"][p].face_box for p in ("person1", "person2")]
    distance = np.linalg.norm(box[0][:, :2] + box[0][:, 2:] / 2 - box[1][:, :2] - box[1][:, 2:] / 2, axis=1)
    diagonal = np.maximum(np.hypot(box[0][:, 2], box[0][:, 3]), np.hypot(box[1][:, 2], box[1][:, 3]))
    assert (distance[close] < 1.5 * diagonal[close]).all() and not (distance[~close] < 1.5 * diagonal[~close]).any()
    assert close[n // 4:].sum() >= 1.5 * scene.fps, "the twin comes close after a clean start"
    for cam in scene.rig.cameras:  # the twin stands on the line to every camera: the target's mouth is hidden
        near = labels.mask(cam, "look-alike", "person1", n, ("on",))
        hidden = near & ~truth[cam]["person1"].visible
        assert hidden.sum() >= 0.5 * scene.fps, cam
        after = labels.mask(cam, "look-alike", "person1", n, ("after",))
        assert np.flatnonzero(after).max() > np.flatnonzero(near).max(), "it walks away afterwards"
    t = np.arange(n) / scene.fps
    on = t[np.any([labels.mask(c, "look-alike", "person1", n, ("on",)) for c in scene.rig.cameras], axis=0)]
    path = body(target, np.linspace(on.min(), on.max(), 40), scene.room.floor_z).center[:, 0]
    assert np.linalg.norm(path - path[0], axis=1).max() < 0.1, "the target keeps still meanwhile"


# --- audio ---------------------------------------------------------------------------------------------------


def _power(audio: np.ndarray, t0: float, t1: float) -> float:
    return float(np.mean(audio[:, int(t0 * FS):int(t1 * FS)] ** 2))


def _hits(audio: np.ndarray, starts: np.ndarray, i: int, j: int, lag: float) -> int:
    """Frames (640 samples from each of `starts`) whose GCC-PHAT of mics i, j peaks within 1.5 samples of `lag`."""
    hits = 0
    for s in starts:
        x = audio[[i, j], s:s + 640] * np.hamming(640)
        X = np.fft.rfft(x, 1280)
        g = np.fft.irfft(X[0] * np.conj(X[1]) / np.maximum(np.abs(X[0] * X[1]), 1e-20), 1280)
        hits += abs(np.argmax(np.concatenate([g[-80:], g[:81]])) - 80 - lag) <= 1.5
    return hits


def test_interferer_is_heard_from_its_position(rig):
    scene = make_scene("sot-sit", 9, 8.0, rig, conditions="interferer")
    plain = make_scene("sot-sit", 9, 8.0, rig)
    source = scene.effects.interferer
    (start, end, _), = source.windows
    acoustics = Acoustics(rt60=0.0)
    audio = _audio(scene, _dry_speech(scene, "procedural"), acoustics, None, lambda k: None)
    quiet = _audio(plain, _dry_speech(plain, "procedural"), acoustics, None, lambda k: None)
    mics = rig.mics.positions.numpy()
    i, j = 0, 8  # one microphone of each array: a long baseline
    lag = (np.linalg.norm(source.position - mics[i]) - np.linalg.norm(source.position - mics[j])) / 340.0 * FS
    starts = np.arange(int((start + 0.2) * FS), int((end - 0.2) * FS) - 640, 640)
    heard = _hits(audio, starts, i, j, lag)
    assert heard >= 0.4 * len(starts), f"the interferer's delay wins in {heard} of {len(starts)} frames"
    assert _hits(quiet, starts, i, j, lag) <= 0.05 * len(starts)
    before = np.arange(int(0.3 * FS), int((start - 0.3) * FS) - 640, 640)
    assert _hits(audio, before, i, j, lag) <= 0.05 * len(before), "and only in its window"
    labels = _labelled(scene, ["cam1"])[2]
    on = labels.mask("cam1", "interferer", "person1", 200, ("on",))
    np.testing.assert_array_equal(on, (np.arange(200) / 25 >= start) & (np.arange(200) / 25 < end))


def test_target_falls_silent_while_another_talks(rig):
    scene = make_scene("mot-stand", 3110, 12.0, rig, conditions="target-silent")
    target, other = scene.people
    frames, _, labels = _labelled(scene, ["cam1"])
    t = frames["cam1"] / 25
    on = labels.mask("cam1", "target-silent", "person1", len(t), ("on",))
    np.testing.assert_array_equal(on, ~target.speech.active(t) & other.speech.active(t))
    assert not labels.mask("cam1", "target-silent", "person2", len(t)).any()
    dry = speech(target.speech, scene.duration, FS, target.f0, np.random.default_rng(target.voice_seed))
    samples = (t[on] * FS).astype(int)
    assert not dry[samples].any(), "the target's source is silent in the labelled frames"
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0])))[::2]
    assert runs.max() >= 2.0 * scene.fps


def _facing_away(scene, t: np.ndarray) -> np.ndarray:
    """(T,) the target faces away from the arrays' centroid by more than 90 degrees."""
    b = body(scene.people[0], t, scene.room.floor_z)
    return np.sum(face_direction(b) * (scene.rig.mics.positions.numpy().mean(0) - mouth(b)), 1) < 0


def test_noise_and_reverb(rig):
    scene = make_scene("sot-sit", 12, 8.0, rig, conditions="noise,reverb")
    assert scene.effects.rt60 == 1.0
    (start, end, snr), = scene.effects.noise
    assert snr <= 5.0
    audio = _audio(scene, _dry_speech(scene, "procedural"), Acoustics(rt60=0.0), None, lambda k: None)
    quiet = ~scene.people[0].speech.active(np.arange(audio.shape[1]) / FS)
    t = np.arange(audio.shape[1]) / FS
    inside = quiet & (t > start + 0.2) & (t < end - 0.2)
    outside = quiet & ((t < start - 0.2) | (t > end + 0.2))
    assert np.mean(audio[:, inside] ** 2) > 100 * np.mean(audio[:, outside] ** 2)
    assert scene.effects.directivity == MOUTH_DIRECTIVITY < 1
    frames, _, labels = _labelled(scene, ["cam2"])
    t = frames["cam2"] / scene.fps
    b = body(scene.people[0], t, scene.room.floor_z)
    towards = scene.rig.mics.positions.numpy().mean(0) - mouth(b)
    cos = np.sum(face_direction(b) * towards, 1) / np.linalg.norm(towards, axis=1)
    away = MOUTH_DIRECTIVITY + (1 - MOUTH_DIRECTIVITY) * cos <= AWAY_GAIN
    np.testing.assert_array_equal(labels.mask("cam2", "reverb", "person1", len(t)), away)
    plain = make_scene("sot-sit", 12, 8.0, rig)
    assert not np.any(_facing_away(plain, t)), "seated at the table, the talker faces the arrays"
    assert away.sum() >= 1.5 * scene.fps and t[away].min() >= 0.45 * scene.duration, "the turn, in the second half"


# --- splits and the command line ---------------------------------------------------------------------------


def test_robust_split_covers_every_condition():
    test, train = SPLITS["av16.3-sim:robust"], SPLITS["av16.3-sim:robust-train"]
    single = {s.conditions[0] for s in test if len(s.conditions) == 1}
    assert len(test) >= 12 and single == {*CONDITIONS, "meeting"}
    assert {s.conditions for s in train} == {s.conditions for s in test}
    seconds = lambda split: sum(s.duration for s in split)  # noqa: E731
    assert seconds(train) >= 4 * seconds(SPLITS["av16.3-sim:train"])
    seeds = [s.seed for part in SPLITS.values() for s in part]
    assert len(seeds) == len(set(seeds)), "every scene of every split has its own seed"


@pytest.mark.slow
@pytest.mark.parametrize("part", ["av16.3-sim:robust", "av16.3-sim:robust-train"])
def test_every_robust_scene_shows_its_condition(part):
    for spec in SPLITS[part]:
        scene = make_scene(spec.scenario, spec.seed, spec.duration, conditions=spec.conditions)
        labels = _labelled(scene)[2]
        assert set(labels.conditions) == set(scene.conditions), f"{spec}: some condition labels no frame"


def test_cli_lists_and_applies_conditions(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="stnet")
    add_simulate_parser(parser.add_subparsers())
    assert run_simulate(parser.parse_args(["simulate", "--list", "--json"])) == 0
    listed = json.loads(capsys.readouterr().out)
    assert set(listed["conditions"]) == set(CONDITIONS) and listed["conditions"]["reverb"]["modality"] == "audio"
    args = ["simulate", "sot-sit", "--out", str(tmp_path), "--duration", "2", "--cameras", "cam1", "--rt60", "0",
            "--workers", "1", "--no-progress", "--condition", "dark"]
    assert run_simulate(parser.parse_args(args)) == 0
    assert read_conditions(tmp_path / "sot-sit-s0").conditions == ["dark"]
    assert run_simulate(parser.parse_args([*args[:-1], "nothing"])) == 1
