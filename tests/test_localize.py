"""Localisation: peaks with non-maximum suppression, sources on a grid, map peaks, directions of arrival
against pyroomacoustics' SRP-PHAT on the same signals, and the gradient refinement of a peak."""

from __future__ import annotations

import math

import numpy as np
import pyroomacoustics as pra
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

import avgeom
from avgeom.roomsim import simulate
from tests._signals import source_frames


@pytest.fixture(scope="module")
def setup(rig):
    return avgeom.AcousticSetup.from_rig(rig)


def _plain_nms(values, points, k, min_separation):
    """Greedy NMS by a plain loop over the points sorted by value."""
    chosen = []
    for i in np.argsort(-values, kind="stable"):
        if all(np.linalg.norm(points[i] - points[j]) >= min_separation for j in chosen):
            chosen.append(i)
        if len(chosen) == k:
            break
    return chosen


@given(seed=st.integers(0, 2**31), k=st.integers(1, 5), sep=st.floats(0.0, 1.0))
def test_top_peaks_equal_a_plain_greedy_loop(seed, k, sep):
    rng = np.random.default_rng(seed)
    points, values = rng.uniform(-1, 1, (60, 3)), rng.standard_normal(60)
    want = _plain_nms(values, points, k, max(sep, 1e-12))
    got = avgeom.top_peaks(values, points, k, sep)
    assert got.index[: len(want)].tolist() == want
    np.testing.assert_array_equal(got.scores[: len(want)], values[want])
    assert np.isneginf(got.scores[len(want):]).all()


def test_localize_two_talkers_on_a_room_grid(rig, setup):
    """Two white-noise talkers in free field, 1.2 m apart: the two peaks, one per talker, each within 10 cm
    of it. The GCF is elongated along the range from the arrays (a second maximum 0.34 m behind the first
    talker), so the suppression radius must exceed that: 0.6 m."""
    talkers = np.array([[0.6, 0.9, 0.5], [-0.5, 0.4, 0.3]])
    m = rig.mics.positions.numpy()
    frames = [source_frames(p, m, n_frames=8, snr_db=20, seed=s) for s, p in enumerate(talkers)]
    gcc = setup.gcc(frames[0] + frames[1])
    lo, hi = np.array([-1.0, 0.0, 0.0]), np.array([1.0, 1.4, 1.0])
    grid = avgeom.PointGrid(avgeom.room_grid(lo, hi, 0.05), setup)
    found = avgeom.localize(gcc, grid, k=2, min_separation=0.6)
    assert found.points.shape == (2, 3) and (found.scores > 0).all()
    errors = np.linalg.norm(found.points[:, None] - talkers[None], axis=-1)
    assert sorted(errors.argmin(1).tolist()) == [0, 1]
    assert errors.min(1).max() <= 0.1
    per_frame = avgeom.localize(gcc, grid, k=2, average=False)
    assert per_frame.points.shape == (8, 2, 3)


def test_map_peak_is_the_stgcf_peak_and_back_projects(rig, setup):
    cam = rig.cameras["cam1"]
    depths = rig.depths("seq24", "cam1")
    grid = avgeom.MapGrid(cam, avgeom.image_grid(360, 288, 6.0), depths, setup)
    p = cam.backproject(np.array([200.0, 120.0]), depths[4].item())
    gcc = setup.gcc(source_frames(p, rig.mics.positions.numpy(), snr_db=20))
    res = avgeom.stgcf(gcc, grid)
    uv, depth, score = avgeom.map_peak(grid(gcc).mean(0), grid.uv.numpy(), grid.depths.numpy())  # numpy in
    assert np.linalg.norm(uv - np.array([200.0, 120.0])) <= 6.0 and abs(depth - depths[4].item()) <= 0.36
    assert 0 < score <= 1
    single = avgeom.map_peak(res.maps[:1], grid.uv, grid.depths[res.k[:1]])
    np.testing.assert_array_equal(single[0], res.peak_uv)
    assert np.linalg.norm(cam.backproject(uv, depth) - p) < 0.5


@pytest.mark.parametrize("azimuth_deg", [30.0, 100.0, -140.0])
def test_doa_agrees_with_pyroomacoustics_srp_phat(rig, azimuth_deg):
    """Array 1 of AV16.3 (8 mics), a white-noise source 1.5 m away simulated by pyroomacoustics: our
    azimuth equals pyroomacoustics' SRP-PHAT azimuth on the same 1 deg grid, and the truth within 1 deg."""
    mics = rig.mics.positions.numpy()[:8]
    centre = mics.mean(0)
    a = math.radians(azimuth_deg)
    source = centre + 1.5 * np.array([math.cos(a), math.sin(a), 0.3])
    x = simulate(np.random.default_rng(1).standard_normal(16000), source, mics, 16000, snr_db=20, seed=0)
    azimuth, elevation = avgeom.doa(avgeom.gcc_phat(avgeom.frame_audio(x, 16000), max_lag=12, upsample=4),
                                    mics, 64000.0)
    nfft = 512
    X = np.array([pra.transform.stft.analysis(s, nfft, nfft // 2).T for s in x])
    srp = pra.doa.algorithms["SRP"]((mics - centre)[:, :2].T, 16000, nfft, c=340.0, num_src=1, dim=2)
    srp.locate_sources(X, freq_range=[300.0, 6000.0])

    def wrap(d):
        return (d + 180.0) % 360.0 - 180.0

    assert abs(wrap(math.degrees(azimuth) - math.degrees(srp.azimuth_recon[0]))) <= 1.0
    assert abs(wrap(math.degrees(azimuth) - azimuth_deg)) <= 1.0
    true_elevation = math.degrees(math.atan2(source[2] - centre[2], np.linalg.norm((source - centre)[:2])))
    assert abs(math.degrees(elevation) - true_elevation) <= 5.0  # the 5 deg elevation grid


def test_refine_converges_from_a_fine_grid_peak(rig):
    """From 2 cm off (the scale of a fine grid's peak) the refinement ends within 5 mm of the source."""
    m = rig.mics.positions.numpy()
    rng = np.random.default_rng(0)
    for seed, p0 in enumerate(np.array([[0.5, 0.3, 0.6], [-0.6, 0.6, 0.8], [0.8, -1.5, 0.4]])):
        gcc = avgeom.gcc_phat(torch.from_numpy(source_frames(p0, m, n_frames=4, snr_db=20, seed=3 + seed)).double(),
                              max_lag=48, upsample=4)
        u = rng.standard_normal(3)
        p = avgeom.refine(gcc, p0 + 0.02 * u / np.linalg.norm(u), m, 64000.0)
        assert isinstance(p, torch.Tensor) and np.linalg.norm(p.numpy() - p0) < 0.005


def test_bad_localisation_input():
    with pytest.raises(ValueError, match=r"values, points: expected \(\.\.\., N\) and \(N, 3\)"):
        avgeom.top_peaks(np.zeros(4), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="k, min_separation"):
        avgeom.top_peaks(np.zeros(4), np.zeros((4, 3)), k=0)
    with pytest.raises(ValueError, match="maps, uv, depths"):
        avgeom.map_peak(np.zeros((2, 3, 4)), np.zeros((3, 3, 2)), np.zeros(2))
    with pytest.raises(ValueError, match="lag_rate"):
        avgeom.doa(np.zeros((1, 28, 97)), np.zeros((8, 3)), 0.0)
