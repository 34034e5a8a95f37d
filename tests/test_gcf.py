"""GCF: the fast path equals a plain loop; the fractional-delay GCF, its gradients and gradient ascent."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from avgeom.gcc import gcc_phat
from avgeom.gcf import GCFOperator, gcf, gcf_at, gcf_fractional
from avgeom.mics import all_pairs
from avgeom.tdoa import lag_table, max_lag_samples
from tests._signals import source_frames
from tests.test_tdoa import av163_mics


def plain_gcf(gcc: np.ndarray, lag_index: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """The reference semantics as a plain loop: mean over pairs of gcc[t, p, lag_index[q, p]]."""
    T, P, _ = gcc.shape
    idx = lag_index.reshape(-1, P)
    out = np.zeros((T, idx.shape[0]))
    for t in range(T):
        for q in range(idx.shape[0]):
            out[t, q] = sum(float(gcc[t, p, idx[q, p]]) for p in range(P)) / P
    out = out.reshape(T, *lag_index.shape[:-1])
    return out if mask is None else out * mask


@st.composite
def gcf_cases(draw):
    """Random GCC (T, P, W), lag indices (..., P) (random or a random walk along each point axis, the
    shape of real grids) and a mask."""
    T, P, W = draw(st.integers(1, 3)), draw(st.integers(1, 7)), draw(st.integers(1, 12))
    shape = tuple(draw(st.lists(st.integers(1, 6), min_size=1, max_size=3)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    if draw(st.booleans()):
        idx = rng.integers(0, W, (*shape, P))
    else:
        steps = rng.integers(-1, 2, (*shape, P)) * (rng.random((*shape, P)) < 0.3)
        idx = np.clip(W // 2 + sum(np.cumsum(steps, axis=a) for a in range(len(shape))), 0, W - 1)
    mask = rng.random(shape) < 0.7 if draw(st.booleans()) else None
    gcc = rng.standard_normal((T, P, W)).astype(draw(st.sampled_from([np.float32, np.float64])))
    return gcc, idx, mask


@given(gcf_cases(), st.sampled_from(["auto", "rows", "diff"]))
def test_fast_path_equals_the_plain_loop(case, encoding):
    gcc, idx, mask = case
    out = GCFOperator(idx, gcc.shape[-1], mask, encoding)(torch.from_numpy(gcc))
    assert out.dtype == torch.from_numpy(gcc).dtype and out.shape == (gcc.shape[0], *idx.shape[:-1])
    np.testing.assert_allclose(out.numpy(), plain_gcf(gcc, idx, mask), atol=1e-6)


@given(gcf_cases())
def test_gcf_function_equals_the_plain_loop(case):
    gcc, idx, _ = case
    out = gcf(gcc, idx)
    assert isinstance(out, np.ndarray)
    np.testing.assert_allclose(out, plain_gcf(gcc, idx), atol=1e-6)


@given(gcf_cases())
def test_paired_gcf_reads_frame_t_at_table_t(case):
    gcc, idx, _ = case
    tables = np.stack([np.roll(idx, t, axis=0) for t in range(gcc.shape[0])])
    out = gcf(gcc, tables, paired=True)
    assert out.shape == tables.shape[:-1]
    for t in range(gcc.shape[0]):
        np.testing.assert_allclose(out[t], plain_gcf(gcc[t: t + 1], tables[t])[0], atol=1e-6)


def test_grid_tables_use_the_change_encoding_and_stay_exact():
    m = av163_mics()
    u, v = np.meshgrid(np.linspace(-1.5, 1.5, 60), np.linspace(0.1, 1.5, 40))
    points = np.stack([u, np.full_like(u, 1.8), v], axis=-1)[None] + np.array([[[[0, 0, 0]]], [[[0, 0.3, 0]]]])
    table = lag_table(points, m, 16000)
    gcc = np.random.default_rng(0).standard_normal((2, 120, 97)).astype(np.float32)
    op = GCFOperator(table, 97)
    assert op.axis is not None and op.nnz < 0.5 * table.lags.size
    np.testing.assert_allclose(op(gcc), plain_gcf(gcc, table.index), atol=1e-6)
    np.testing.assert_allclose(gcf(gcc, table), op(gcc), atol=1e-6)


def test_large_tables_choose_the_axis_from_sampled_lines_and_stay_exact():
    """Above 2^20 entries the change axis is chosen from a sample of lines: on a room lattice (1.5 M
    entries) it is the axis with the fewest changes counted over the whole table, and the GCF equals a
    plain gather; a single long line (no other axis to sample) is encoded too."""
    m = av163_mics()
    x, y, z = np.meshgrid(np.linspace(-0.8, 0.8, 20), np.linspace(-2.0, 2.0, 40), np.linspace(0.2, 0.95, 16),
                          indexing="ij")
    index = torch.as_tensor(lag_table(np.stack([x, y, z], axis=-1), m, 16000).index)
    changes = [int(torch.count_nonzero(index.diff(dim=a))) for a in range(3)]
    looked_up = [120 * index[..., 0].numel() // index.shape[a] + 2 * changes[a] for a in range(3)]
    gcc = torch.from_numpy(np.random.default_rng(2).standard_normal((2, 120, 97)))
    plain = gcc[:, torch.arange(120), index].sum(-1) / 120
    op = GCFOperator(index, 97)
    assert op.axis == int(np.argmin(looked_up)) and op.nnz == min(looked_up)
    torch.testing.assert_close(op(gcc), plain, rtol=0, atol=1e-12)
    line = index.reshape(-1, 120)[:9000]  # 1.08 M entries along one axis
    torch.testing.assert_close(GCFOperator(line, 97, encoding="diff")(gcc), plain.reshape(2, -1)[:, :9000],
                               rtol=0, atol=1e-12)


def test_lag_index_and_gcc_checks():
    gcc = np.zeros((2, 3, 5))
    with pytest.raises(ValueError, match=r"lag_index: values in \[5, 5\] outside the GCC.s 5 lags \[0, 4\]"):
        gcf(gcc, np.full((4, 3), 5))
    with pytest.raises(ValueError, match="lag_index: expected integer"):
        gcf(gcc, np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"gcc: expected shape \(T, 3, 5\)"):
        GCFOperator(np.zeros((4, 3), dtype=int), 5)(np.zeros((2, 4, 5)))
    table = lag_table(np.ones((4, 3)), av163_mics(), 16000)
    with pytest.raises(ValueError, match="gcc: expected 97 lags"):
        gcf(np.zeros((1, 120, 1281)), table)
    with pytest.raises(ValueError, match=r"lag_index: expected shape \(2, ..., 3\) with paired=True"):
        gcf(gcc, np.zeros((3, 4, 3), dtype=int), paired=True)
    with pytest.raises(ValueError, match="mask: expected bool of shape"):
        GCFOperator(np.zeros((4, 3), dtype=int), 5, mask=np.ones(3, dtype=bool))


@pytest.mark.parametrize("kernel", ["linear", "cubic"])
def test_fractional_gcf_is_exact_at_whole_lags(kernel):
    rng = np.random.default_rng(1)
    gcc = rng.standard_normal((3, 6, 21))
    idx = rng.integers(0, 21, (10, 6))
    np.testing.assert_allclose(gcf_fractional(gcc, idx.astype(float), kernel), plain_gcf(gcc, idx), atol=1e-12)


def test_linear_kernel_interpolates_and_edges_are_replicated():
    gcc = np.arange(10.0)[None, None]  # one frame, one pair, value = lag index
    pos = np.array([[2.25], [7.5], [-3.0], [12.0]])
    np.testing.assert_allclose(gcf_fractional(gcc, pos, "linear")[0], [2.25, 7.5, 0.0, 9.0])
    np.testing.assert_allclose(gcf_fractional(gcc, pos[:2], "cubic")[0], [2.25, 7.5])  # cubic is exact on lines
    with pytest.raises(ValueError, match="kernel"):
        gcf_fractional(gcc, pos, "sinc")


@pytest.mark.parametrize("kernel", ["linear", "cubic"])
def test_gradcheck_points_and_mics(kernel):
    m = torch.as_tensor(av163_mics()[[0, 3, 9, 12]]).requires_grad_()
    pairs = all_pairs(4)
    gcc = torch.randn(2, 6, 2 * max_lag_samples(m.detach(), 16000, pairs) + 1, dtype=torch.float64)
    p = torch.tensor([[0.61, 0.93, 0.77], [-0.4, -1.3, 0.52]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: gcf_at(gcc, a, b, 16000.0, pairs, kernel=kernel), (p, m))


def test_gradients_reach_pixels_and_depths_through_the_camera(rig):
    cam = rig.cameras["cam2"]
    uv = torch.tensor([[170.3, 140.6]], dtype=torch.float64, requires_grad=True)
    depth = torch.tensor([2.73], dtype=torch.float64, requires_grad=True)
    m = rig.mics.positions
    gcc = torch.randn(1, 120, 97, dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda a, d: gcf_at(gcc, cam.backproject(a, d), m, 16000.0), (uv, depth))


@pytest.mark.parametrize("source", [[0.5, 0.3, 0.6], [-0.4, -0.2, 0.5], [-0.6, 0.6, 0.8]])
def test_gradient_ascent_converges_to_a_simulated_source(source):
    m = av163_mics()
    p0 = np.array(source)
    frames = source_frames(p0, m, n_frames=4, snr_db=20, seed=3)
    gcc = gcc_phat(torch.from_numpy(frames).double(), max_lag=48, upsample=4)
    p = torch.tensor(p0 + np.array([-0.03, 0.02, -0.02]), requires_grad=True)  # 4.1 cm off
    opt = torch.optim.Adam([p], lr=0.003)
    for _ in range(200):
        opt.zero_grad()
        loss = -gcf_at(gcc, p, torch.from_numpy(m), 64000.0).mean()
        loss.backward()
        opt.step()
    assert np.linalg.norm(p.detach().numpy() - p0) < 0.005
