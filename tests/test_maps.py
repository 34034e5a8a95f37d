"""Acoustic maps on a camera: depth lists, the room mask, stGCF, vgGCF, selection rules and streaming."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from avgeom import (
    AcousticSetup,
    Framing,
    GCCStream,
    MapGrid,
    Selection,
    StGCFStream,
    box_grid,
    depth_list,
    image_grid,
    room_grid,
    room_mask,
    stgcf,
    vggcf,
)
from tests._reference import plain_lag_index, plain_mask, plain_stgcf, plain_vggcf
from tests._signals import source_frames


@pytest.fixture(scope="module")
def setup(rig) -> AcousticSetup:
    return AcousticSetup.from_rig(rig)


@pytest.fixture(scope="module")
def coarse_grid(rig, setup) -> MapGrid:
    """cam1's image on a 12 px grid (30 x 24) at seq24's depths."""
    return MapGrid(rig.cameras["cam1"], image_grid(360, 288, step=12.0), rig.depths("seq24", "cam1"), setup)


def source_history(rig, setup, uv, depth, camera="cam1", n_frames=15, seed=0) -> torch.Tensor:
    """GCC (n_frames, P, W) of a free-field white-noise source at pixel uv and depth of a camera."""
    p = rig.cameras[camera].backproject(np.asarray(uv, dtype=float), np.float64(depth))
    return setup.gcc(torch.from_numpy(source_frames(p, setup.mic_positions.numpy(), n_frames=n_frames,
                                                    snr_db=10, seed=seed)))


def test_depth_lists(rig):
    """The reference's Blist / Ilist (its cfgSeqSet), read from the rig file."""
    want = 1.5 + 0.35 * torch.arange(9.0, dtype=torch.float64)
    torch.testing.assert_close(rig.depths("seq24-2p-0111", "cam1"), want)
    torch.testing.assert_close(rig.depths("seq11", "cam2")[-1], torch.tensor(4.1, dtype=torch.float64))
    for cam in ("cam1", "cam2", "cam3"):
        torch.testing.assert_close(rig.depths("seq25", cam), rig.depths("seq24", cam))
        torch.testing.assert_close(rig.depths("seq30-2p-1101", cam), rig.depths("seq24", cam))
        torch.testing.assert_close(rig.depths("sot-walk-3", cam), rig.depths("seq24", cam))  # simulated
    assert rig.depths("seq01", "cam3")[0] == 2.3 and depth_list(2.0, 0.5, 3).tolist() == [2.0, 2.5, 3.0]
    with pytest.raises(ValueError, match="no depth list for 'cam9'"):
        rig.depths("seq24", "cam9")


@given(lo=st.lists(st.floats(-5, 5), min_size=3, max_size=3), size=st.lists(st.floats(0.05, 4), min_size=3, max_size=3),
       step=st.floats(0.03, 1.0))
def test_room_grid_fills_the_box_strictly_inside(lo, size, step):
    lo_, hi_ = np.array(lo), np.array(lo) + np.array(size)
    g = room_grid(lo_, hi_, step)
    assert g.ndim == 4 and g.shape[-1] == 3
    assert room_mask(g, (lo_, hi_)).all()
    for axis in range(3):
        line = np.moveaxis(g[..., axis], axis, 0).reshape(g.shape[axis], -1)[:, 0]
        np.testing.assert_allclose(np.diff(line), step, rtol=1e-9)  # a `step` lattice ...
        np.testing.assert_allclose(line[0] - lo_[axis], hi_[axis] - line[-1], atol=1e-9)  # ... centred
        assert line[0] - lo_[axis] <= step / 2 + 1e-9  # ... that leaves no gap wider than a cell


def test_room_grid_bad_boxes():
    with pytest.raises(ValueError, match="hi > lo"):
        room_grid((0, 0, 0), (1, 0, 1))
    with pytest.raises(ValueError, match="3 coordinates"):
        room_grid((0, 0), (1, 1))
    with pytest.raises(ValueError, match="step > 0"):
        room_grid((0, 0, 0), (1, 1, 1), 0)


def test_room_mask_is_strict():
    room = ((-1.8, -7.2, -0.04), (1.8, 2.0, 1.56))
    p = np.array([[0, 0, 0.5], [1.8, 0, 0.5], [0, 0, -0.04], [0, 1.999, 1.559], [0, 0, -0.05]])
    np.testing.assert_array_equal(room_mask(p, room), [True, False, False, True, False])


def test_setup_from_rig(setup):
    assert (setup.max_lag, setup.width, setup.lag_rate, setup.pairs.shape) == (48, 97, 16000.0, (120, 2))
    up = AcousticSetup(setup.mic_positions, setup.pairs, 16000.0, upsample=4)
    assert (up.width, up.lag_rate, up.source_box) == (385, 64000.0, None)
    with pytest.raises(ValueError, match=r"frames: expected shape \(T, 16, N\)"):
        setup.gcc(torch.zeros(2, 8, 640))


def test_map_grid_equals_the_plain_computation(rig, setup, coarse_grid):
    cam = rig.cameras["cam1"]
    uv = coarse_grid.uv.reshape(-1, 2).numpy()
    points = cam.depth_planes(uv, coarse_grid.depths.numpy())
    mask = plain_mask(points)
    assert 0.2 < mask.mean() < 0.9  # the mask matters on this grid
    np.testing.assert_array_equal(coarse_grid.mask.reshape(9, -1).numpy(), mask)
    gcc = source_history(rig, setup, (200, 120), 2.55, n_frames=2)
    lag = plain_lag_index(points, setup.mic_positions.numpy(), setup.pairs.numpy(), 16000, 48)
    want = np.stack([gcc.numpy()[t][np.arange(120), lag].mean(-1) * mask for t in range(2)])
    np.testing.assert_allclose(coarse_grid(gcc).reshape(2, 9, -1).numpy(), want, atol=1e-6)


@pytest.mark.parametrize("m2", [1, 3])
def test_stgcf_equals_the_reference_selection(rig, setup, coarse_grid, m2):
    gcc = source_history(rig, setup, (150, 100), 2.2, seed=m2)
    gcc[4] *= 1.5  # an older frame that wins despite its penalty
    res = stgcf(gcc, coarse_grid, Selection(m2=m2))
    lag = setup.lag_index(coarse_grid.points).reshape(9, -1, 120).numpy()
    t, k, maps, best = plain_stgcf(gcc.numpy().astype(np.float64), lag, coarse_grid.mask.reshape(9, -1).numpy(), m2)
    assert res.t.tolist() == t and res.k.tolist() == k and t[0] == 10
    np.testing.assert_allclose(res.maps.reshape(m2, -1).numpy(), maps[np.arange(m2), k], atol=1e-6)
    np.testing.assert_array_equal(res.peak_uv.numpy(), coarse_grid.uv.reshape(-1, 2)[best].numpy())
    assert res.depth_index == k[0] and res.depth == pytest.approx(1.5 + 0.35 * k[0])
    assert torch.all(res.scores[:-1] >= res.scores[1:])


def test_stgcf_finds_a_free_field_source(rig, setup):
    grid = MapGrid(rig.cameras["cam3"], image_grid(360, 288, step=6.0), rig.depths("seq24", "cam3"), setup)
    res = stgcf(source_history(rig, setup, (181.0, 143.0), 2.6, camera="cam3"), grid)
    assert np.linalg.norm(res.peak_uv.numpy() - [181.0, 143.0]) < 15 and res.depth_index == 2


def test_selection_rules_penalty_and_depth_rules():
    peaks = torch.tensor([[0.50, 0.90, 0.89], [0.10, 0.20, 0.30], [0.95, 0.10, 0.10]], dtype=torch.float64)
    t, k, s = Selection(m2=2, rule="frames").choose(peaks)
    assert t.tolist() == [2, 0] and k.tolist() == [0, 1]
    t, k, s = Selection(m2=3, rule="maps").choose(peaks)
    assert t.tolist() == [2, 0, 0] and k.tolist() == [0, 1, 2]  # two depths of frame 0
    torch.testing.assert_close(s, torch.tensor([0.95, 0.90, 0.89], dtype=torch.float64))
    torch.testing.assert_close(Selection().weights(15)[[0, 14]], torch.tensor([1.0, 0.825], dtype=torch.float64))
    assert Selection(penalty=0.0).weights(15).eq(1).all()
    with pytest.raises(ValueError, match="m2: 4 maps asked of 3 frames"):
        Selection(m2=4).choose(peaks)
    for bad in ({"rule": "best"}, {"depth_rule": "median"}, {"m2": 0}, {"penalty": -1.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            Selection(**bad)
    with pytest.raises(ValueError, match=r"penalty: slope 0.1 makes frame 14 weigh"):
        Selection(penalty=0.1).weights(15)


def test_depth_rules_on_maps(rig, setup, coarse_grid):
    gcc = source_history(rig, setup, (150, 100), 2.2)
    peak = stgcf(gcc, coarse_grid, Selection(m2=3, rule="maps", depth_rule="peak"))
    mode = stgcf(gcc, coarse_grid, Selection(m2=3, rule="maps", depth_rule="mode"))
    assert peak.depth_index == int(peak.k[0])
    counts = torch.bincount(mode.k)
    assert mode.depth_index == int(torch.nonzero(counts == counts.max())[0])  # the most frequent, ties smallest


def test_vggcf_equals_the_reference(rig, setup):
    cam = rig.cameras["cam2"]
    depths = rig.depths("seq24", "cam2")
    gcc = source_history(rig, setup, (170, 120), 3.0, camera="cam2", seed=5)
    face, search = (160.0, 105.0, 24.0, 30.0), (110.0, 60.0, 120.0, 120.0)
    res = vggcf(gcc, cam, setup, depths, face, search)
    assert res.maps.shape == (3, 40, 40) and res.maps.dtype == torch.float64
    face_uv, search_uv = box_grid(*face).reshape(-1, 2).numpy(), box_grid(*search).reshape(-1, 2).numpy()
    t, k, maps = plain_vggcf(gcc.numpy().astype(np.float64), cam, face_uv, search_uv, depths.numpy(),
                             setup.mic_positions.numpy(), setup.pairs.numpy(), 16000, 48,
                             backproject=lambda c, uv, d: c.depth_planes(uv, d))
    assert res.t.tolist() == t and res.k.tolist() == k
    np.testing.assert_allclose(res.maps.reshape(3, -1).numpy(), maps, atol=1e-6)
    assert np.linalg.norm(res.peak_uv.numpy() - [170, 120]) < 12


def test_vggcf_maps_are_row_y_col_x_on_non_square_boxes(rig, setup):
    cam = rig.cameras["cam1"]
    gcc = source_history(rig, setup, (250, 90), 2.2)
    res = vggcf(gcc, cam, setup, rig.depths("seq24", "cam1"), (240, 80, 20, 20), (130, 60, 180, 60))
    assert res.maps.shape == (3, 20, 60)
    row, col = divmod(int(res.maps[0].argmax()), 60)
    uv = box_grid(130, 60, 180, 60)[row, col]
    assert uv[0] > 200 and np.linalg.norm(uv.numpy() - [250, 90]) < 15


def test_vggcf_without_a_face_is_stgcf_over_the_search_box(rig, setup):
    cam = rig.cameras["cam1"]
    depths = rig.depths("seq24", "cam1")
    gcc = source_history(rig, setup, (150, 100), 2.2)
    search = (90.0, 40.0, 120.0, 120.0)
    fallback = vggcf(gcc, cam, setup, depths, None, search)
    full = stgcf(gcc, MapGrid(cam, box_grid(*search), depths, setup), Selection(m2=3))
    assert fallback.t.tolist() == full.t.tolist() and fallback.k.tolist() == full.k.tolist()
    torch.testing.assert_close(fallback.maps, full.maps)
    torch.testing.assert_close(fallback.peak_uv, full.peak_uv)


def test_vggcf_tiny_face_boxes_and_bad_boxes(rig, setup):
    cam = rig.cameras["cam1"]
    gcc = source_history(rig, setup, (150, 100), 2.2)
    res = vggcf(gcc, cam, setup, rig.depths("seq24", "cam1"), (149, 99, 2, 2), (90, 40, 120, 120))
    assert res.maps.shape == (3, 40, 40)  # a 2 x 2 px face still gives a 2 x 2 guidance grid
    with pytest.raises(ValueError, match=r"face_box: expected \(x, y, w, h\)"):
        vggcf(gcc, cam, setup, rig.depths("seq24", "cam1"), (149, 99, 0, 2), (90, 40, 120, 120))
    with pytest.raises(ValueError, match=r"search_box: expected \(x, y, w, h\)"):
        vggcf(gcc, cam, setup, rig.depths("seq24", "cam1"), None, (90, 40, 120))
    with pytest.raises(ValueError, match=r"gcc: expected shape \(T, 120, 97\) for this setup"):
        vggcf(gcc[..., 1:-1], cam, setup, rig.depths("seq24", "cam1"), None, (90, 40, 120, 120))


def test_gcc_stream_matches_batch_gcc_in_any_chunking(setup):
    x = np.random.default_rng(0).standard_normal((16, 16000)).astype(np.float32)
    frames = Framing.from_seconds(16000).frames(torch.from_numpy(x))
    batch = setup.gcc(frames)
    stream = GCCStream(setup, history=20)
    start = 0
    for size in (100, 639, 1, 2000, 5000, 260, 8000):
        stream.push(torch.from_numpy(x[:, start: start + size]))
        start += size
    assert start == 16000 and stream.count == batch.shape[0] == 49
    torch.testing.assert_close(stream.window(48, 20), batch[29:49])
    torch.testing.assert_close(stream.frames(torch.tensor([40, 30])), batch[[40, 30]])
    with pytest.raises(ValueError, match=r"audio frames 27 ... 48 are not all in the stream"):
        stream.window(48, 22)
    with pytest.raises(ValueError, match=r"audio frames 48 ... 49"):
        stream.window(49, 2)
    with pytest.raises(ValueError, match=r"samples: expected shape \(16, S\)"):
        stream.push(x[:8])
    bad = x[:, :10].copy()
    bad[0, 3] = np.inf
    with pytest.raises(ValueError, match="samples: contains NaN or infinite"):
        stream.push(bad)
    assert stream.count == 49  # rejected input leaves the stream as it was


def test_stgcf_stream_equals_batch_and_computes_each_audio_frame_once(rig, setup, coarse_grid):
    audio = np.random.default_rng(4).standard_normal((16, 640 * 30)).astype(np.float32)
    batch = setup.gcc(Framing.from_seconds(16000).frames(torch.from_numpy(audio)))
    computed = []

    class Counting:  # the grid's operator, counting the frames it is asked to map
        def __init__(self, operator):
            self.operator = operator

        def __getattr__(self, name):
            return getattr(self.operator, name)

        def __call__(self, gcc, dtype=None):
            computed.append(gcc.shape[0])
            return self.operator(gcc, dtype)

    streamed = MapGrid(rig.cameras["cam1"], coarse_grid.uv, coarse_grid.depths, setup)  # = coarse_grid
    streamed.operator = Counting(streamed.operator)
    stream = GCCStream(setup)
    other = MapGrid(rig.cameras["cam2"], image_grid(360, 288, step=12.0), rig.depths("seq24", "cam2"), setup)
    cam1, cam2 = StGCFStream(stream, streamed), StGCFStream(stream, other)  # two cameras, one GCC
    for fr in range(1, 31):  # 25 fps: 640 new samples per video frame
        stream.push(torch.from_numpy(audio[:, 640 * (fr - 1): 640 * fr]))
        if fr < 8:  # audio frame 2 fr - 2 needs 14 before it
            with pytest.raises(ValueError, match="are not all in the stream"):
                cam1.at_video_frame(fr, 25.0)
            continue
        a = stream.framing.audio_frame(fr, 25.0)
        assert a == 2 * fr - 2
        got = cam1.at_video_frame(fr, 25.0)
        want = stgcf(batch[a - 14: a + 1], coarse_grid)
        assert got.t.tolist() == want.t.tolist() and got.k.tolist() == want.k.tolist()
        torch.testing.assert_close(got.maps, want.maps)
        torch.testing.assert_close(got.peak_uv, want.peak_uv)
        cam2.at_video_frame(fr, 25.0)
    assert computed[0] == 15 and set(computed[1:]) == {2}  # then two new audio frames per video frame


def test_stream_rejects_a_grid_built_for_another_rate(rig, setup, coarse_grid):
    fast = AcousticSetup(setup.mic_positions, setup.pairs, 48000.0, source_box=setup.source_box)
    with pytest.raises(ValueError, match="lag table is for a 16000 Hz lag rate, the stream's GCC is at 48000 Hz"):
        StGCFStream(GCCStream(fast), coarse_grid)
    up = AcousticSetup(setup.mic_positions, setup.pairs, 16000.0, upsample=2)
    with pytest.raises(ValueError, match="lag rate"):
        StGCFStream(GCCStream(up), coarse_grid)
    with pytest.raises(ValueError, match=r"m1: expected 1 \.\.\. 15"):
        StGCFStream(GCCStream(setup), coarse_grid, m1=16)


def test_vggcf_search_box_beyond_the_lens_range_is_masked(rig, setup):
    """A crop at the image corner reaches pixels no lens ray lands on: their maps are 0, not an error."""
    cam = rig.cameras["cam1"]
    corner = (cam.width - 60.0, cam.height - 60.0, 120.0, 120.0)  # half the crop is outside the image
    points = cam.depth_planes(box_grid(*corner), rig.depths("seq24", "cam1"))
    unimageable = ~torch.isfinite(points).all(-1)
    assert unimageable.any()  # the premise: some crop pixels lie beyond the distortion's range
    gcc = source_history(rig, setup, (cam.width - 30.0, cam.height - 30.0), 2.5)
    maps = vggcf(gcc, cam, setup, rig.depths("seq24", "cam1"), None, corner)
    assert torch.isfinite(maps.maps).all()
    for i, k in enumerate(maps.k.tolist()):
        assert (maps.maps[i][unimageable[k]] == 0).all()
    assert not setup.mask(torch.full((2, 3), float("nan"))).any()
