"""Several cameras fused into one 3D track (`stnet.multicam`), `stnet track --cameras` and `stnet eval --fuse`.

Triangulation: noise-free projections of random points into the real AV16.3 cameras must give the point
back; a camera with a huge error must not pull it. Fusion: tracks made by projecting a known 3D path into
the three cameras (pixel noise, an audio point with noise), with one camera drifting and one losing the
face for a while; the fused track must follow the path, leave those cameras out while they are wrong,
and its projection into each camera must be where the path projects.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from stnet.commands import main
from stnet.model.losses import qam_label
from stnet.multicam import FusionConfig, Ray, fuse, predicted_error_px, triangulate, write_fused_csv, write_fused_json
from stnet.strict_json import loads_strict
from stnet.tracks import Track

FPS = 25.0


def _rays(rig, point: np.ndarray, sigma: float = 1.0) -> list[Ray]:
    """The exact rays through `point` of the cameras that see it."""
    rays = []
    for camera in rig.cameras.values():
        if not camera.is_visible(point):
            continue
        uv = camera.project(point)
        centre = camera.center.numpy()
        rays.append(Ray(centre, camera.backproject(uv, np.float64(1.0)) - centre, sigma, float(camera.K[1, 1])))
    return rays


@settings(max_examples=25, deadline=None)
@given(st.floats(0.5, 1.7), st.floats(-2.0, 0.5), st.floats(0.6, 1.4))
def test_triangulation_of_exact_rays_is_the_point(rig, x, y, z):
    point = np.array([x, y, z])
    rays = _rays(rig, point)
    assume(len(rays) >= 2)
    for subset in (rays, rays[:2], rays[-2:]):
        found, covariance = triangulate(subset)
        assert np.linalg.norm(found - point) < 1e-6
        assert np.all(np.linalg.eigvalsh(covariance) > 0)


def test_a_camera_with_a_large_error_does_not_pull_the_point(rig):
    point = np.array([1.3, -0.5, 0.9])
    rays = _rays(rig, point)
    bad = rays[2]._replace(direction=rays[2].direction + np.array([0.05, 0.0, 0.0]), sigma_px=1e4)
    found, _ = triangulate([*rays[:2], bad])
    assert np.linalg.norm(found - point) < 1e-3
    assert triangulate(rays[:1]) is None  # one ray and no audio fix no point
    found, covariance = triangulate(rays[:1], audio=point + np.array([0.0, 0.0, 0.05]), sigma_audio=0.1)
    assert np.linalg.norm(found - point) < 0.06 and covariance.shape == (3, 3)


@given(st.floats(0.01, 0.999))
def test_predicted_error_inverts_the_qam_label(q):
    import torch

    error = float(predicted_error_px(q))
    label = float(qam_label(torch.tensor([[error, 0.0]]), torch.zeros(1, 2))[0])
    assert label == pytest.approx(q, rel=1e-6, abs=1e-9)
    assert predicted_error_px(1.0) == 0.0 and math.isinf(predicted_error_px(0.0))


def _path(t: np.ndarray) -> np.ndarray:
    """Face-box centre (head) of a talker walking at 0.34 m/s in front of the cameras, (T, 3) m."""
    return np.stack([1.2 + 0.1 * t, -1.3 + 0.33 * t, np.full_like(t, 0.95)], axis=1)


def _mouth(t: np.ndarray, config: FusionConfig) -> np.ndarray:
    heading = np.array([0.1, 0.33, 0.0]) / np.hypot(0.1, 0.33)
    return _path(t) + np.array([0.0, 0.0, config.mouth_drop_m]) + config.mouth_forward_m * heading


@pytest.fixture(scope="module")
def scene(rig):
    """Per-camera tracks of the walking talker: cam2 drifts 60 px right on frames 20-34 (quality still
    high), cam3 has no face on frames 5-9; cam3's frames are 13 ms later than the others'."""
    config = FusionConfig()
    rng = np.random.default_rng(0)
    n = 60
    times = {c: np.arange(n) / FPS + (0.013 if c == "cam3" else 0.0) for c in rig.cameras}
    tracks = {}
    for name, camera in rig.cameras.items():
        t = times[name]
        uv = camera.project(_path(t)) + rng.normal(0, 1.0, (n, 2))
        state = ["track"] * n
        if name == "cam2":
            uv[20:35, 0] += 60
        if name == "cam3":
            state[5:10] = ["clamped"] * 5
        xyz = _mouth(t, config) + rng.normal(0, 0.03, (n, 3))
        tracks[name] = [Track("person1", np.arange(n), t, uv, xyz, np.full(n, 0.95), state)]
    return tracks, times, fuse(tracks, rig, times, config)


def test_fused_track_follows_the_path_and_drops_the_unreliable_cameras(scene):
    _, times, result = scene
    (fused,) = result.tracks
    assert result.reference == "cam1"
    assert np.array_equal(fused.frames, np.arange(60)) and np.allclose(fused.times, times["cam1"])
    error = np.linalg.norm(fused.xyz - _mouth(fused.times, FusionConfig()), axis=1)
    print("fused error, m: median", np.median(error[10:]), "max", error[10:].max())
    assert np.median(error[10:]) < 0.02 and error[10:].max() < 0.05
    for k in range(21, 35):  # the drifted camera is out, the other two in
        assert fused.cameras[k] == "cam1+cam3" and fused.state[k] == "fused"
    for k in range(6, 10):
        assert fused.cameras[k] == "cam1+cam2"
    assert fused.cameras[45] == "cam1+cam2+cam3"
    assert np.nanmax(fused.residual_px[40:]) < 5


def test_projection_into_each_camera_is_the_path_at_its_own_frames(rig, scene):
    _, times, result = scene
    for name, camera in rig.cameras.items():
        (track,) = result.per_camera[name]
        inside = track.times <= times["cam1"][-1]
        assert np.allclose(track.times, times[name][track.frames])
        distance = np.linalg.norm(track.uv - camera.project(_path(track.times)), axis=1)[inside][10:]
        assert np.median(distance) < 2.0
        assert set(track.state) <= {"fused", "not-used", "coast"}
    assert result.per_camera["cam2"][0].state[25] == "not-used"


def test_a_speaker_seen_by_no_camera_is_held(rig):
    n = 30
    t = np.arange(n) / FPS
    tracks = {}
    for name, camera in rig.cameras.items():
        state = ["track"] * 10 + ["clamped"] * 20  # left every view after frame 9
        xyz = _mouth(t, FusionConfig())
        tracks[name] = [Track("p", np.arange(n), t, camera.project(_path(t)), xyz, np.full(n, 0.9), state)]
    (fused,) = fuse(tracks, rig, {c: t for c in rig.cameras}).tracks
    assert fused.state[:10] == ["fused"] * 10 and fused.state[10:] == ["coast"] * 20
    assert np.allclose(fused.xyz[12:], fused.xyz[12], atol=1e-9)  # held where it was, not coasting away


def _lone_camera(rig, depth_error_m: float) -> tuple[dict, dict]:
    """The walking talker's tracks where cam2 and cam3 drop out on frames 30-59 (cam2 clamped at the
    edge, cam3 on another speaker's clothes: `stray`) and cam1, alone, reports a 3D point `depth_error_m`
    too far along its ray there (its own depth guess through a speech pause)."""
    n, config = 60, FusionConfig()
    t = np.arange(n) / FPS
    cam1 = rig.cameras["cam1"]
    centre = cam1.center.numpy()
    tracks = {}
    for name, camera in rig.cameras.items():
        state = ["track"] * n
        xyz = _mouth(t, config)
        if name == "cam1":
            away = xyz - centre
            xyz[30:] += depth_error_m * away[30:] / np.linalg.norm(away[30:], axis=1, keepdims=True)
        else:
            state[30:] = ["clamped" if name == "cam2" else "no-face+stray"] * 30
        tracks[name] = [Track("p", np.arange(n), t, camera.project(_path(t)), xyz, np.full(n, 0.95), state)]
    return tracks, {c: t for c in rig.cameras}


def test_a_camera_left_alone_keeps_the_fused_depth(rig):
    tracks, times = _lone_camera(rig, depth_error_m=1.0)
    (fused,) = fuse(tracks, rig, times).tracks
    assert fused.cameras[:30] == ["cam1+cam2+cam3"] * 30
    assert fused.cameras[30:] == ["cam1"] * 30 and fused.state[30:] == ["single"] * 30  # stray and clamped: out
    error = np.linalg.norm(fused.xyz - _mouth(fused.times, FusionConfig()), axis=1)
    print("fused error with cam1 alone, m: max", error[30:].max())
    # 1.2 s alone with a depth 1 m off: with one speaker the livelier filter (single_accel) lets the point
    # drift 0.22 m, the several-speaker level 0.12 m
    assert error[30:].max() < 0.25
    # weighed as when several cameras agree, that one camera's depth pulls the point along its ray
    (pulled,) = fuse(tracks, rig, times, FusionConfig(sigma_audio_single=0.3)).tracks
    assert np.linalg.norm(pulled.xyz - _mouth(pulled.times, FusionConfig()), axis=1)[50:].min() > 0.4


def _swapped(rig) -> tuple[dict, dict]:
    """Two talkers (person1 on the walking path, person2 on a parallel one 1 m towards -x) seen by the
    three cameras; from frame 30 on the trackers of cam1 and cam3 have swapped them (each one's person1
    track is on person2 and back), while cam2 keeps them apart."""
    n, config = 60, FusionConfig()
    t = np.arange(n) / FPS
    other = np.array([-1.0, 0.0, 0.0])
    tracks = {}
    for name, camera in rig.cameras.items():
        uv1, uv2 = camera.project(_path(t)), camera.project(_path(t) + other)
        if name in ("cam1", "cam3"):
            uv1[30:], uv2[30:] = uv2[30:].copy(), uv1[30:].copy()
        tracks[name] = [Track("person1", np.arange(n), t, uv1, _mouth(t, config), np.full(n, 0.95), ["track"] * n),
                        Track("person2", np.arange(n), t, uv2, _mouth(t, config) + other, np.full(n, 0.95),
                              ["track"] * n)]
    return tracks, {c: t for c in rig.cameras}


def test_cameras_on_another_speaker_are_dropped(rig):
    """Two cameras that swapped the speakers agree with each other, and outvote the third in the
    consensus; the rival gate drops them, since each stands on the other speaker's predicted head."""
    tracks, times = _swapped(rig)
    one, two = fuse(tracks, rig, times).tracks  # the default rival_px, 20 px
    assert one.cameras[30:] == ["cam2"] * 30 and two.cameras[30:] == ["cam2"] * 30
    for track, shift in ((one, 0.0), (two, -1.0)):
        error = np.linalg.norm(track.xyz - _mouth(track.times, FusionConfig()) - [shift, 0.0, 0.0], axis=1)
        print(track.speaker, "with the rival gate, m: max", error[30:].max())
        assert error[30:].max() < 0.15
    plain, _ = fuse(tracks, rig, times, FusionConfig(rival_px=0.0)).tracks
    loose = np.linalg.norm(plain.xyz - _mouth(plain.times, FusionConfig()), axis=1)
    print("person1 without, m: max", loose[30:].max(), plain.cameras[30:35])
    assert loose[30:].max() > 0.5  # the swapped pair carries person1 onto person2


def _stuck(rig) -> tuple[dict, dict]:
    """The walking talker's tracks where cam3's tracker stops on the background from frame 30: its
    estimate stays 60 px right of where it lost the face (quality still high, state `no-face`), its 3D
    point on that ray at the talker's depth."""
    n, config = 60, FusionConfig()
    t = np.arange(n) / FPS
    tracks = {}
    for name, camera in rig.cameras.items():
        uv, xyz, state = camera.project(_path(t)), _mouth(t, config), ["track"] * n
        if name == "cam3":
            uv[30:] = uv[30] + [60.0, 0.0]
            centre = camera.center.numpy()
            xyz[30:] = centre + float(camera.depth(_path(t[30:31]))[0]) * (
                camera.backproject(uv[30:], np.ones(n - 30)) - centre)
            state[30:] = ["no-face"] * 30
        tracks[name] = [Track("p", np.arange(n), t, uv, xyz, np.full(n, 0.93), state)]
    return tracks, {c: t for c in rig.cameras}


def test_a_camera_on_the_background_is_left_out_by_the_others_agreement(rig):
    """Triangulated with the two right cameras, the stuck camera is not the farthest from the point, so
    dropping the farthest keeps it and follows it; leaving out the camera without which the others agree
    (the default while one speaker is tracked) keeps cam1 and cam2."""
    tracks, times = _stuck(rig)
    for mode in ("single", "leave-one-out"):
        (fused,) = fuse(tracks, rig, times, FusionConfig(consensus=mode)).tracks
        error = np.linalg.norm(fused.xyz - _mouth(fused.times, FusionConfig()), axis=1)
        print(mode, "max error, m:", error[30:].max())
        assert fused.cameras[31:] == ["cam1+cam2"] * 29 and error[30:].max() < 0.02
    (farthest,) = fuse(tracks, rig, times, FusionConfig(consensus="farthest")).tracks
    error = np.linalg.norm(farthest.xyz - _mouth(farthest.times, FusionConfig()), axis=1)
    print("farthest: max error, m:", error[30:].max(), farthest.cameras[59])
    assert "cam3" in farthest.cameras[59] and error[30:].max() > 0.3


def test_with_several_speakers_the_default_consensus_drops_the_farthest(rig):
    """On the swapped scene without the rival gate, leaving one out fuses person1 differently; the
    default ("single") fuses both speakers exactly as dropping the farthest does."""
    tracks, times = _swapped(rig)
    runs = {mode: fuse(tracks, rig, times, FusionConfig(consensus=mode, rival_px=0.0)).tracks
            for mode in ("single", "farthest", "leave-one-out")}
    same = [[a.cameras == b.cameras and np.array_equal(a.xyz, b.xyz) for a, b in zip(runs[mode], runs["farthest"])]
            for mode in ("single", "leave-one-out")]
    assert same == [[True, True], [False, True]]


def _turning(t: np.ndarray) -> np.ndarray:
    """Face-box centre (T, 3) m of a talker who walks towards +y at 0.5 m/s and turns to +x at frame 30."""
    before, after = np.minimum(t, 30 / FPS), np.maximum(t - 30 / FPS, 0.0)
    return np.stack([1.2 + 0.5 * after, -1.3 + 0.5 * before, np.full_like(t, 0.95)], axis=1)


def test_a_lone_walker_who_turns_is_followed_without_lag(rig):
    """With one speaker the fused filter moves with `single_accel` (1 m^2/s^3): after a turn the fused head
    stays within 2 px of the walker in every camera (1.4); with the several-speaker level (0.1) it lags 3 px."""
    n = 60
    t = np.arange(n) / FPS
    rng = np.random.default_rng(1)
    tracks = {name: [Track("p", np.arange(n), t, camera.project(_turning(t)) + rng.normal(0, 0.5, (n, 2)),
                           _turning(t) + np.array([0.0, 0.0, -0.056]), np.full(n, 0.95), ["track"] * n)]
              for name, camera in rig.cameras.items()}
    worst = {}
    for accel in (FusionConfig.single_accel, FusionConfig().kalman.accel):
        result = fuse(tracks, rig, {c: t for c in rig.cameras}, FusionConfig(single_accel=accel))
        worst[accel] = max(np.linalg.norm(result.per_camera[c][0].uv - camera.project(_turning(t)), axis=1)[30:].max()
                           for c, camera in rig.cameras.items())
    print("largest image error after the turn, px, by accel:", worst)
    assert worst[1.0] < 2.0 and worst[0.1] > 2.5


def test_several_speakers_are_fused_with_the_slower_filter(rig):
    tracks, times = _swapped(rig)
    a, b = (fuse(tracks, rig, times, FusionConfig(single_accel=x)).tracks for x in (1.0, 5.0))
    assert all(np.array_equal(x.xyz, y.xyz) for x, y in zip(a, b, strict=True))


def test_a_speaker_who_starts_after_the_reference_frames_has_an_empty_track(rig):
    n = 10
    t = np.arange(n) / FPS
    path = _path(t)
    tracks = {name: [Track(s, np.arange(n), t + start, camera.project(path), _mouth(t, FusionConfig()),
                           np.full(n, 0.9), ["track"] * n) for s, start in (("early", 0.0), ("late", 5.0))]
              for name, camera in rig.cameras.items()}
    result = fuse(tracks, rig, {c: t for c in rig.cameras})
    assert [(f.speaker, len(f.frames)) for f in result.tracks] == [("early", n), ("late", 0)]
    assert [len(tr.frames) for tr in result.per_camera["cam2"]] == [n, 0]


def test_files_are_strict_and_complete(tmp_path, scene):
    _, _, result = scene
    path = write_fused_csv(result, tmp_path / "tracks3d.csv")
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 60 and rows[0].keys() == {"frame", "time", "speaker", "x", "y", "z", "cameras", "state",
                                                   "residual_px"}
    assert float(rows[30]["x"]) == pytest.approx(result.tracks[0].xyz[30, 0], abs=1e-5)
    schema = json.loads((tmp_path / "tracks3d.schema.json").read_text())
    assert [f["name"] for f in schema["fields"]] == list(rows[0])
    doc = loads_strict(write_fused_json(result, tmp_path / "tracks3d.json", sequence="s").read_text())
    assert doc["meta"] == {"sequence": "s", "reference_camera": "cam1"} and "xyz" in doc["units"]
    assert sorted(doc["tracks"][0]["uv"]) == ["cam1", "cam2", "cam3"]


def test_fusion_refuses_unknown_cameras_and_bad_settings(rig, scene):
    tracks, times, _ = scene
    with pytest.raises(KeyError, match="cam9"):
        fuse({"cam9": tracks["cam1"]}, rig, {"cam9": times["cam1"]})
    with pytest.raises(ValueError, match=r"FusionConfig\.gate_px"):
        FusionConfig(gate_px=0.0)
    with pytest.raises(ValueError, match=r"FusionConfig\.sigma_audio_single"):
        FusionConfig(sigma_audio_single=-1.0)
    with pytest.raises(ValueError, match=r"FusionConfig\.rival_px"):
        FusionConfig(rival_px=-1.0)
    with pytest.raises(ValueError, match=r"FusionConfig\.single_accel"):
        FusionConfig(single_accel=0.0)
    with pytest.raises(ValueError, match=r"FusionConfig\.feedback: expected one of off, on, single, got True"):
        FusionConfig(feedback=True)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"FusionConfig\.consensus: expected one of farthest, leave-one-out, single"):
        FusionConfig(consensus="best")  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    from stnet.sim import simulate

    root = tmp_path_factory.mktemp("multicam")
    return simulate("sot-sit", 5, root, 0.4, cameras=["cam1", "cam2"], workers=1, progress=False)


def test_track_command_with_cameras_writes_the_fused_files(tmp_path, simulated, capsys):
    out = tmp_path / "out"
    assert main(["track", str(simulated), "--cameras", "cam2,cam1", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["reference_camera"] == "cam2" and summary["speakers"] == ["person1"]
    for name in ("tracks3d.csv", "tracks3d.schema.json", "tracks3d.json", "trajectories3d.png"):
        assert (out / name).stat().st_size > 0, name
    for cam in ("cam1", "cam2"):
        for name in ("tracks.csv", "tracks.json", "trajectories.png", "tracker.csv"):
            assert (out / cam / name).stat().st_size > 0, (cam, name)
    doc = loads_strict((out / "tracks3d.json").read_text())
    assert len(doc["tracks"][0]["frames"]) == summary["frames"] > 0
    assert main(["track", str(simulated), "--cameras", "cam1,cam7", "--out", str(tmp_path / "bad")]) == 2
    assert "cam7" in capsys.readouterr().err and not (tmp_path / "bad").exists()


def test_eval_fuse_adds_fused_rows_and_axis_errors(tmp_path, simulated, capsys):
    out = tmp_path / "eval"
    assert main(["eval", str(simulated), "--methods", "stnet", "--fuse", "--feedback", "off", "--out", str(out),
                 "--json"]) == 0
    doc = loads_strict((out / "results.json").read_text())
    methods = [(r["method"], r["camera"]) for r in doc["rows"]]
    assert methods == [("stnet", "cam1"), ("stnet", "cam2"), ("stnet-fused", "cam1"), ("stnet-fused", "cam2")]
    for r in doc["rows"]:
        assert r["mae_3d_m"] is not None and all(r[f"mae_{a}_m"] is not None for a in "xyz")
        assert max(r["mae_x_m"], r["mae_y_m"], r["mae_z_m"]) <= r["mae_3d_m"] + 1e-9
    assert "mae_x_m" in doc["units"] and "stnet-fused" in doc["methods"]
    assert "### 3D error per axis (m)" in (out / "results.md").read_text()
    # in step with feedback: with two cameras a fused point holds both, so nothing is recentred: the same rows
    assert main(["eval", str(simulated), "--methods", "stnet", "--fuse", "--feedback", "on", "--out",
                 str(tmp_path / "fb"), "--json"]) == 0
    capsys.readouterr()
    stepped = loads_strict((tmp_path / "fb" / "results.json").read_text())["rows"]
    assert stepped[:len(doc["rows"])] == doc["rows"]
    alone = [{**r, "method": "stnet-multicam"} for r in doc["rows"] if r["method"] == "stnet"]
    assert stepped[len(doc["rows"]):] == alone  # each camera's own tracks, none recentred


@pytest.mark.parametrize("name", ["../cam1", ".hidden", "a/b"])
def test_track_cameras_refuses_names_that_would_leave_the_output_folder(tmp_path, name, capsys):
    out = tmp_path / "out"
    assert main(["track", str(tmp_path), "--cameras", f"cam1,{name}", "--out", str(out)]) == 2
    assert "--cameras: expected a plain file or folder name" in capsys.readouterr().err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def three_cameras(tmp_path_factory):
    from stnet.sim import simulate

    root = tmp_path_factory.mktemp("three")
    return simulate("sot-sit", 5, root, 0.6, workers=1, progress=False)


@pytest.fixture(scope="module")
def shipped():
    from stnet.model import load_model

    return load_model(None)


def _same_tracks(a, b):
    assert [t.speaker for t in a] == [t.speaker for t in b]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.frames, y.frames)
        np.testing.assert_array_equal(x.uv, y.uv)
        np.testing.assert_array_equal(x.xyz, y.xyz)
        assert x.state == y.state


def test_cameras_in_step_without_feedback_are_the_fusion_of_the_single_tracks(three_cameras, shipped):
    from stnet.data.av163 import read_av163_sequence
    from stnet.multicam import track_cameras
    from stnet.tracker import track_sequence

    seq = read_av163_sequence(three_cameras)
    result = track_cameras(shipped, seq, ["cam2", "cam1", "cam3"], fusion=FusionConfig(feedback="off"),
                           progress=False)
    single = {c: track_sequence(shipped, seq, c, progress=False) for c in ("cam2", "cam1", "cam3")}
    for c, tracks in single.items():
        _same_tracks(result.single[c], tracks)
    offline = fuse(single, seq.rig, {c: seq.frame_times(c) for c in single})
    assert result.fused.reference == offline.reference == "cam2"
    for x, y in zip(result.fused.tracks, offline.tracks, strict=True):
        np.testing.assert_array_equal(x.frames, y.frames)
        np.testing.assert_array_equal(x.xyz, y.xyz)
        assert x.cameras == y.cameras and x.state == y.state
    for c in single:
        _same_tracks(result.fused.per_camera[c], offline.per_camera[c])


def _recentred(result, cameras=("cam1", "cam2", "cam3")) -> dict[str, list[str]]:
    return {c: [s for tr in result.single[c] for s in tr.state if "recentre" in s.split("+")] for c in cameras}


def _displaced(seq, camera: str, person: str, dx: float) -> dict:
    from stnet.tracker import initial_boxes

    boxes = {c: {p: b for p, (_, b) in initial_boxes(seq, c).items()} for c in seq.cameras}
    x, y, w, h = boxes[camera][person]
    boxes[camera][person] = (x + dx, y, w, h)
    return boxes


def test_feedback_recentres_the_camera_that_lost_the_speaker(three_cameras, shipped):
    """cam3 starts 70 px beside the face: cam1 and cam2 fix the talker, cam3 disagrees, and with feedback
    its crop is put on the fused point's projection; the others are never moved. With one speaker,
    "single" is "on"."""
    from stnet.data.av163 import read_av163_sequence
    from stnet.multicam import track_cameras

    seq = read_av163_sequence(three_cameras)
    boxes = _displaced(seq, "cam3", "person1", -70.0)
    face = seq.truth("cam3")["person1"].face_box
    truth = face[:, :2] + face[:, 2:] / 2
    runs = {mode: track_cameras(shipped, seq, ["cam1", "cam2", "cam3"], boxes, fusion=FusionConfig(feedback=mode),
                                progress=False) for mode in ("off", "on", "single")}
    tags = _recentred(runs["on"])
    assert tags["cam3"] and not tags["cam1"] and not tags["cam2"]
    last = {mode: r.single["cam3"][0] for mode, r in runs.items()}
    errors = {mode: np.linalg.norm(t.uv[-5:] - truth[t.frames[-5:]], axis=1) for mode, t in last.items()}
    assert errors["on"].max() < 10.0 < errors["off"].min()
    _same_tracks(runs["single"].single["cam3"], runs["on"].single["cam3"])


@pytest.fixture(scope="module")
def two_speakers(tmp_path_factory):
    from stnet.sim import simulate

    return simulate("mot-cross", 5, tmp_path_factory.mktemp("two"), 0.6, workers=1, progress=False)


def test_single_feedback_leaves_cameras_alone_while_two_speakers_are_tracked(two_speakers, shipped):
    """The same displaced start with two speakers tracked from frame 0: "on" recentres the camera,
    "single" never does, and gives the tracks of "off"."""
    from stnet.data.av163 import read_av163_sequence
    from stnet.multicam import track_cameras

    seq = read_av163_sequence(two_speakers)
    boxes = _displaced(seq, "cam3", "person1", -70.0)
    runs = {mode: track_cameras(shipped, seq, ["cam1", "cam2", "cam3"], boxes, fusion=FusionConfig(feedback=mode),
                                progress=False) for mode in ("off", "on", "single")}
    assert _recentred(runs["on"])["cam3"]
    assert not any(_recentred(runs["single"]).values())
    for c in ("cam1", "cam2", "cam3"):
        _same_tracks(runs["single"].single[c], runs["off"].single[c])
