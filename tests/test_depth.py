"""Audio depth along a camera ray (`stnet.depth`) and the 3D constant-velocity Kalman filter (`stnet.kalman`).

Depth: a white-noise talker simulated in an anechoic AV16.3-sized room (pyroomacoustics, 20 dB SNR); the
ray search through its true pixel must find its depth within a few centimetres, and a silent window
must not be trusted. Kalman: against a textbook implementation written out here with explicit inverses,
and on a noisy constant-velocity track.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from avgeom import AcousticSetup, Framing, room_mask
from avgeom.roomsim import simulate
from stnet.depth import DepthTrack, PooledGCF, pooled_gcc, ray_depth, ray_depth_range, refine_peak
from stnet.kalman import ConstantVelocityKalman, KalmanNoise, ray_measurement, transition

SOURCES = 6
"""Simulated talkers per camera."""


def _talkers(rig, camera, n: int, seed: int) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """n (pixel (2,), depth m, world point (3,)) inside the source box and 0.2 m inside the room's walls."""
    rng = np.random.default_rng(seed)
    lo, hi = (np.asarray(b) + s for b, s in zip(rig.room_box, (0.2, -0.2)))
    out = []
    while len(out) < n:
        uv = rng.uniform([20, 20], [camera.width - 20, camera.height - 20])
        depth = float(rng.uniform(1.3, 4.5))
        p = camera.backproject(uv, np.float64(depth))
        if room_mask(p, rig.source_box) and room_mask(p, (lo, hi)):
            out.append((uv, depth, p))
    return out


def _window(rig, point: np.ndarray, seed: int, silent: bool = False) -> torch.Tensor:
    """GCC (15, P, width) of the 15 audio frames of a white-noise talker at `point` (or of noise alone)."""
    framing = Framing.from_seconds(rig.fs)
    n = framing.hop * 16 + framing.length
    rng = np.random.default_rng(seed)
    if silent:
        x = rng.standard_normal((rig.mics.positions.shape[0], n)).astype(np.float32)
    else:
        x = simulate(rng.standard_normal(n), point, rig.mics.positions.numpy(), rig.fs, snr_db=20, seed=seed)
    return AcousticSetup.from_rig(rig).gcc(framing.frames(torch.from_numpy(x))[-15:]).double()


def _field(rig, point: np.ndarray, seed: int, silent: bool = False) -> PooledGCF:
    return PooledGCF(pooled_gcc(_window(rig, point, seed, silent)), AcousticSetup.from_rig(rig))


@pytest.fixture(scope="module")
def found(rig) -> dict[str, list]:
    """Per camera: (true depth, `RayDepth`) for SOURCES simulated talkers, searched at their true pixels."""
    out = {}
    for c, (name, camera) in enumerate(rig.cameras.items()):
        out[name] = [(depth, ray_depth(_field(rig, p, 10 * c + k), camera, uv, rig.source_box))
                     for k, (uv, depth, p) in enumerate(_talkers(rig, camera, SOURCES, seed=c))]
    return out


@pytest.mark.parametrize("camera", ["cam1", "cam2", "cam3"])
def test_ray_search_finds_the_talkers_depth(found, camera):
    errors = np.array([r.depth - depth for depth, r in found[camera]])
    print(camera, "depth errors, mm:", np.round(1e3 * errors, 1))
    assert np.abs(errors).max() < 0.03
    assert np.median(np.abs(errors)) < 0.01


def test_ray_point_is_on_the_ray_at_its_depth(rig, found):
    for name, rows in found.items():
        camera = rig.cameras[name]
        for _, r in rows:
            assert float(camera.depth(r.point)) == pytest.approx(r.depth, abs=1e-9)


def test_a_talker_is_confident_and_silence_is_not(rig, found):
    camera = rig.cameras["cam1"]
    uv, _, p = _talkers(rig, camera, 1, seed=5)[0]
    silent = ray_depth(_field(rig, p, 3, silent=True), camera, uv, rig.source_box)
    talking = [r.confidence for rows in found.values() for _, r in rows]
    noise = KalmanNoise()
    assert silent.confidence < noise.full_confidence < np.median(talking)
    assert noise.audio_sigma(silent.confidence) > 3 * noise.sigma_audio  # weighed at most 1/9 of a talker


@given(st.floats(0.0, 100.0), st.floats(0.001, 1.0), st.floats(0.5, 20.0))
def test_audio_error_grows_as_the_inverse_square_of_a_weak_confidence(confidence, sigma, full):
    noise = KalmanNoise(sigma_audio=sigma, min_confidence=0.0, full_confidence=full)
    expected = sigma if confidence >= full else sigma * (full / max(confidence, 1e-9)) ** 2
    assert noise.audio_sigma(confidence) == pytest.approx(expected, rel=1e-12)
    assert noise.audio_sigma(confidence) >= noise.audio_sigma(confidence + 1.0)


def test_noise_levels_refuse_a_full_confidence_below_the_trusted_one():
    with pytest.raises(ValueError, match=r"KalmanNoise\.full_confidence"):
        KalmanNoise(min_confidence=6.0, full_confidence=3.0)


def test_refinement_beats_the_search_grid(rig):
    """The refined depth is closer than the nearest 2 cm grid depth would be for most talkers."""
    camera = rig.cameras["cam2"]
    coarse, fine = [], []
    for k, (uv, depth, p) in enumerate(_talkers(rig, camera, 4, seed=11)):
        field = _field(rig, p, 40 + k)
        fine.append(abs(ray_depth(field, camera, uv, rig.source_box).depth - depth))
        coarse.append(abs(ray_depth(field, camera, uv, rig.source_box, step=0.1, refine_step=0.1).depth - depth))
    assert np.median(fine) < np.median(coarse)


def test_an_offset_source_is_found_off_the_ray(rig):
    """A talker 7 cm below the tracked point: the search over backproject(uv, d) + offset finds it."""
    camera, offset = rig.cameras["cam3"], np.array([0.0, 0.0, -0.07])
    for k, (_, _, p) in enumerate(_talkers(rig, camera, 3, seed=13)):
        uv = camera.project(p - offset)
        r = ray_depth(_field(rig, p, 50 + k), camera, uv, rig.source_box, offset)
        assert np.linalg.norm(r.point.numpy() - p) < 0.02


def test_table_and_exact_gcf_agree(rig):
    camera = rig.cameras["cam1"]
    p = _talkers(rig, camera, 1, seed=17)[0][2]
    field = _field(rig, p, 70)
    jitter = torch.randn(200, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    points = torch.as_tensor(p) + 0.05 * jitter
    assert torch.allclose(field(points), field.exact(points), atol=0.01)
    assert float(field.exact(torch.as_tensor(p))) > float(field.exact(points).median())


def test_depth_range_ends_on_the_box(rig):
    camera = rig.cameras["cam1"]
    lo, hi = (b.numpy() for b in rig.source_box)
    for uv in ([30.0, 40.0], [180.0, 144.0], [330.0, 250.0]):
        near, far = ray_depth_range(camera, uv, rig.source_box)
        ends = camera.backproject(np.array([uv, uv]), np.array([near, far]))
        inside = camera.backproject(np.array(uv), np.float64((near + far) / 2))
        assert room_mask(inside, rig.source_box)
        gap = np.minimum(np.abs(ends - lo), np.abs(ends - hi)).min(axis=1)  # distance to the nearest face
        assert gap.max() < 1e-9 or near == pytest.approx(1e-6)


def test_pooled_gcc_is_the_weighted_mean():
    g = torch.rand(5, 3, 7, dtype=torch.float64)
    out = pooled_gcc(g, [4, 1], [3.0, 1.0])
    assert torch.allclose(out[0], (3 * g[4] + g[1]) / 4)
    assert torch.allclose(pooled_gcc(g)[0], g.mean(0))
    with pytest.raises(ValueError, match="weights"):
        pooled_gcc(g, [0, 1], [0.0, 0.0])


def test_refine_peak_finds_the_talker_in_3d(rig):
    camera = rig.cameras["cam3"]
    for k, (_, _, p) in enumerate(_talkers(rig, camera, 3, seed=21)):
        start = p + np.array([0.04, -0.03, 0.03])  # 5.8 cm off, as a tracked face centre is from the mouth
        field = _field(rig, p, 60 + k)
        point, value = refine_peak(field, start, rig.source_box)
        assert value == pytest.approx(float(field(point)))
        assert value >= float(field(torch.as_tensor(p))) - 1e-3  # at least as high as at the talker
        # the two arrays resolve range worse than direction: the peak may slide a few cm along a ridge
        assert np.linalg.norm(point.numpy() - p) < 0.15


def test_depth_track_follows_the_audio_and_holds_through_silence(rig):
    setup, camera = AcousticSetup.from_rig(rig), rig.cameras["cam2"]
    uv, _, p = _talkers(rig, camera, 2, seed=31)[1]  # 2.7 m away (close talkers get lower confidence)
    track = DepthTrack(camera, setup, rig.source_box)
    talking, silent = pooled_gcc(_window(rig, p, 1)), pooled_gcc(_window(rig, p, 2, silent=True))
    xyz, _, trusted = track.update(silent, uv, 0.0)
    assert not trusted and np.linalg.norm(xyz - p) > 0.1  # silent from the start: no depth yet
    for k in range(1, 6):
        xyz, _, trusted = track.update(talking, uv, 0.04 * k)
        assert trusted
    assert np.linalg.norm(xyz - p) < 0.03
    for k in range(6, 16):
        xyz, r, trusted = track.update(silent, uv, 0.04 * k)
        assert not trusted and r.confidence < track.filter.noise.min_confidence
    assert np.linalg.norm(xyz - p) < 0.05  # the silent frames keep the smoothed depth


def test_weak_audio_far_from_the_track_is_not_used(rig):
    """After a talker fixed the track, a weak peak (below full_confidence, here 5) 1 m nearer along the
    same ray is gated out; the talker's own peak is used again."""
    setup, camera = AcousticSetup.from_rig(rig), rig.cameras["cam2"]
    uv, depth, p = _talkers(rig, camera, 2, seed=31)[1]
    far = camera.backproject(uv, np.float64(depth - 1.0))
    track = DepthTrack(camera, setup, rig.source_box)
    for k in range(5):
        xyz, _, trusted = track.update(pooled_gcc(_window(rig, p, 1)), uv, 0.04 * k)
        assert trusted
    track.filter.noise = dataclasses.replace(track.filter.noise, full_confidence=5.0)
    xyz, r, trusted = track.update(pooled_gcc(_window(rig, far, 3)), uv, 0.2)
    assert abs(r.depth - (depth - 1.0)) < 0.1 and 2.0 < r.confidence < 5.0  # a weak peak at the other talker
    assert not trusted and np.linalg.norm(xyz - p) < 0.05
    xyz, _, trusted = track.update(pooled_gcc(_window(rig, p, 4)), uv, 0.24)
    assert trusted and np.linalg.norm(xyz - p) < 0.05


# --- Kalman ----------------------------------------------------------------------------------------------


def _textbook(x, P, steps, noise: KalmanNoise):
    """Predict / update with explicit inverses, P = (I - K H) P: the plain formulas."""
    for dt, z, H, R in steps:
        F = np.eye(6)
        F[:3, 3:] = dt * np.eye(3)
        Q = noise.accel * (np.kron([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]], np.eye(3)))
        x, P = F @ x, F @ P @ F.T + Q
        Hx = np.hstack([H, np.zeros((H.shape[0], 3))])
        K = P @ Hx.T @ np.linalg.inv(Hx @ P @ Hx.T + R)
        x = x + K @ (z - Hx @ x)
        P = (np.eye(6) - K @ Hx) @ P
    return x, P


@given(st.integers(0, 2**31 - 1))
def test_kalman_equals_the_textbook_filter(seed):
    rng = np.random.default_rng(seed)
    noise = KalmanNoise(accel=float(rng.uniform(0.01, 2)), init_speed=float(rng.uniform(0.1, 1)))
    kf = ConstantVelocityKalman(noise)
    x0 = rng.normal(size=3)
    kf.start(x0, np.eye(3) * 0.04)
    steps = []
    for _ in range(8):
        k = int(rng.integers(2, 4))
        H = np.linalg.qr(rng.normal(size=(3, 3)))[0][:k]
        A = rng.normal(size=(k, k))
        steps.append((float(rng.uniform(0.01, 0.2)), rng.normal(size=k), H, A @ A.T + 0.01 * np.eye(k)))
    P0 = np.zeros((6, 6))
    P0[:3, :3], P0[3:, 3:] = np.eye(3) * 0.04, np.eye(3) * noise.init_speed**2
    x_ref, P_ref = _textbook(np.concatenate([x0, np.zeros(3)]), P0, steps, noise)
    for dt, z, H, R in steps:
        kf.predict(dt)
        kf.update(z, H, R)
    assert np.allclose(kf.x, x_ref, atol=1e-9)
    assert np.allclose(kf.P, P_ref, atol=1e-9)


@given(st.integers(0, 2**31 - 1))
def test_mahalanobis_distance_is_the_textbook_one(seed):
    rng = np.random.default_rng(seed)
    kf = ConstantVelocityKalman(KalmanNoise())
    kf.start(rng.normal(size=3), np.eye(3) * 0.04)
    kf.predict(float(rng.uniform(0.01, 0.5)))
    k = int(rng.integers(1, 4))
    H = rng.normal(size=(k, 3))
    A = rng.normal(size=(k, k))
    R, z = A @ A.T + 0.01 * np.eye(k), rng.normal(size=k)
    v = z - H @ kf.x[:3]
    assert kf.distance2(z, H, R) == pytest.approx(float(v @ np.linalg.inv(H @ kf.P[:3, :3] @ H.T + R) @ v), rel=1e-9)


@given(st.integers(0, 2**31 - 1))
def test_diffusing_after_a_prediction_is_predicting_with_the_summed_noise(seed):
    rng = np.random.default_rng(seed)
    a, extra, dt = (float(v) for v in rng.uniform([0.01, 0.0, 0.0], [1.0, 5.0, 0.5]))
    x0 = rng.normal(size=3)
    one, both = ConstantVelocityKalman(KalmanNoise(accel=a)), ConstantVelocityKalman(KalmanNoise(accel=a + extra))
    for kf in (one, both):
        kf.start(x0, np.eye(3) * 0.04)
        kf.predict(dt)
    one.diffuse(dt, extra)
    assert np.allclose(one.P, both.P, rtol=1e-12, atol=1e-15) and np.array_equal(one.x, both.x)


def test_transition_of_zero_time_is_the_identity():
    F, Q = transition(0.0, 1.0)
    assert np.array_equal(F, np.eye(6)) and not Q.any()


def test_kalman_smooths_a_noisy_constant_velocity_track():
    rng = np.random.default_rng(0)
    dt, n = 0.04, 250
    truth = np.array([0.3, -1.0, 0.2]) + np.arange(n)[:, None] * dt * np.array([0.4, 0.3, 0.0])
    raw = truth + rng.normal(scale=0.05, size=truth.shape)
    kf = ConstantVelocityKalman(KalmanNoise(accel=0.05))
    out = []
    for k, z in enumerate(raw):
        if k == 0:
            kf.start(z, np.eye(3) * 0.05**2)
        else:
            kf.predict(dt)
            kf.update(z, np.eye(3), np.eye(3) * 0.05**2)
        out.append(kf.position)
    err_raw = np.linalg.norm(raw - truth, axis=1)[20:].mean()
    err_kf = np.linalg.norm(np.array(out) - truth, axis=1)[20:].mean()
    assert err_kf < 0.5 * err_raw
    assert np.abs(kf.x[3:] - [0.4, 0.3, 0.0]).max() < 0.15  # the velocity is learnt too


def test_ray_measurement_axes(rig):
    camera = rig.cameras["cam1"]
    centre = camera.center.numpy()
    direction = camera.backproject(np.array([100.0, 80.0]), np.float64(1.0)) - centre
    z, H, R = ray_measurement(centre, direction, 3.0, 400.0, sigma_px=2.0)
    assert H.shape == (2, 3) and np.allclose(H @ H.T, np.eye(2)) and np.allclose(H @ direction, 0)
    assert np.allclose(R, np.eye(2) * (2 * 3 / 400) ** 2)
    for depth in (1.0, 4.0):  # every point of the ray measures the same
        assert np.allclose(H @ (centre + depth * direction), z)


def test_confine_keeps_the_track_in_the_box_and_slow():
    kf = ConstantVelocityKalman(KalmanNoise(max_speed=1.0))
    kf.start(np.zeros(3), np.eye(3) * 0.01)
    kf.x[3:] = [5.0, 0.0, -0.5]
    kf.predict(1.0)  # to x = 5 m, beyond the box
    kf.confine(np.full(3, -1.0), np.full(3, 1.0))
    assert np.allclose(kf.position, [1.0, 0.0, -0.5]) and np.allclose(kf.x[3:], [0.0, 0.0, -0.5])
    kf.x[3:] = [3.0, 4.0, 0.0]
    kf.confine(np.full(3, -1.0), np.full(3, 1.0))
    assert np.allclose(kf.x[3:], [0.6, 0.8, 0.0])


def test_depth_track_restarts_when_the_image_track_jumps(rig):
    camera = rig.cameras["cam2"]
    (uv, _, p), (uv2, _, p2) = _talkers(rig, camera, 2, seed=31)
    track = DepthTrack(camera, AcousticSetup.from_rig(rig), rig.source_box)
    for k in range(3):
        track.update(pooled_gcc(_window(rig, p, 1)), uv, 0.04 * k)
    xyz, _, trusted = track.update(pooled_gcc(_window(rig, p2, 2)), uv2, 0.12)  # the image track jumped
    assert trusted and np.linalg.norm(xyz - p2) < 0.05


def test_depth_option_reaches_the_tracker_config():
    import argparse

    from stnet.commands.track import add_tracker_options, tracker_config
    from stnet.tracker import TrackerConfig

    parser = argparse.ArgumentParser()
    add_tracker_options(parser)
    assert tracker_config(parser.parse_args([]), None).depth == "ray"
    assert tracker_config(parser.parse_args(["--depth", "dkmax"]), None).depth == "dkmax"
    with pytest.raises(ValueError, match="depth"):
        TrackerConfig(depth="planes")  # type: ignore[arg-type]


def test_lags_are_the_tdoa_in_samples(rig):
    """The fast path of `PooledGCF.lags` against `avgeom.tdoa` (validated inputs, seconds)."""
    from avgeom import tdoa

    setup = AcousticSetup.from_rig(rig)
    field = PooledGCF(torch.zeros(1, setup.pairs.shape[0], setup.width, dtype=torch.float64), setup)
    points = torch.rand(50, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(1)) * 3 - 1
    expected = tdoa(points, setup.mic_positions, setup.pairs, setup.c) * setup.lag_rate + (setup.width - 1) / 2
    assert torch.allclose(field.lags(points), expected, atol=1e-9)
