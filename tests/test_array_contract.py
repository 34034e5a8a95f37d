"""The array contract over every public callable: numpy in -> numpy out, torch in -> torch out, decided
from every array argument (positional or keyword); numpy mixed with a tensor that requires grad gives
torch with the gradient; results on the inputs' device, in their floating dtype where the function keeps
it. Parametrised over kind x dtype x device (CPU always, CUDA when present)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import avgeom

RIG = avgeom.load_rig("av16.3")
CAM = RIG.cameras["cam1"]
SETUP = avgeom.AcousticSetup.from_rig(RIG)
MICS = RIG.mics.positions.numpy()
GRID = avgeom.MapGrid(CAM, avgeom.image_grid(360, 288, step=24.0), RIG.depths("seq24", "cam1")[:3], SETUP)
DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
_rng = np.random.default_rng(0)
POINTS = CAM.backproject(_rng.uniform([20, 20], [340, 260], (5, 2)), _rng.uniform(1.5, 3.0, 5))
FRAMES = avgeom.Framing.from_seconds(16000).frames(_rng.standard_normal((16, 640 * 16)))[:15]
GCC = SETUP.gcc(FRAMES)


def _stream_window(frames):
    stream = avgeom.GCCStream(SETUP)
    stream.push(frames)
    return stream.window(stream.count - 1, 2)


def _stream_stgcf(frames):
    stream = avgeom.GCCStream(SETUP)
    stream.push(frames)
    return avgeom.StGCFStream(stream, GRID).at_audio_frame(stream.count - 1).maps


# name -> (function of converted arrays, the arrays as numpy, whether the output keeps the input dtype)
CASES = {
    "tdoa": (lambda p, m: avgeom.tdoa(points=p, mic_positions=m), (POINTS, MICS), True),
    "lag_table": (lambda p, m: avgeom.lag_table(p, mic_positions=m, lag_rate=16000).lags, (POINTS, MICS), False),
    "gcc_phat": (lambda f: avgeom.gcc_phat(frames=f, max_lag=48), (FRAMES[:2, :4],), True),
    "gcf": (lambda g, i: avgeom.gcf(g, lag_index=i), (GCC, SETUP.lag_index(POINTS)), True),
    "gcf_fractional": (lambda g, x: avgeom.gcf_fractional(g, position=x), (GCC, SETUP.lag_index(POINTS) + 0.25), True),
    "gcf_at": (lambda g, p, m: avgeom.gcf_at(g, p, m, lag_rate=16000.0), (GCC, POINTS, MICS), True),
    "GCFOperator": (lambda g: avgeom.GCFOperator(SETUP.lag_index(POINTS), SETUP.width)(gcc=g), (GCC,), True),
    "room_grid": (lambda lo, hi: avgeom.room_grid(lo, hi=hi, step=0.5), tuple(b.numpy() for b in RIG.source_box),
                  False),
    "room_mask": (lambda p, lo, hi: avgeom.room_mask(p, (lo, hi)), (POINTS, *(b.numpy() for b in RIG.source_box)),
                  False),
    "Camera.project": (lambda p: CAM.project(points=p), (POINTS,), True),
    "Camera.depth": (lambda p: CAM.depth(p), (POINTS,), True),
    "Camera.is_visible": (lambda p: CAM.is_visible(p), (POINTS,), False),
    "Camera.backproject": (lambda uv, d: CAM.backproject(uv, depth=d), (np.array([[10.0, 20.0]]), np.array([2.0])),
                           True),
    "Camera.depth_planes": (lambda uv, d: CAM.depth_planes(uv, d), (np.array([[10.0, 20.0]]), np.array([2.0, 3.0])),
                            True),
    "Framing.frames": (lambda x: avgeom.Framing.from_seconds(16000).frames(signal=x), (np.ones((2, 1000)),), True),
    "frame_audio": (lambda x: avgeom.frame_audio(x, 16000), (np.ones((2, 1000)),), True),
    "AcousticSetup.gcc": (lambda f: SETUP.gcc(f), (FRAMES[:2],), True),
    "AcousticSetup.lag_index": (lambda p: SETUP.lag_index(p), (POINTS,), False),
    "AcousticSetup.mask": (lambda p: SETUP.mask(p), (POINTS,), False),
    "MapGrid": (lambda g: GRID(g), (GCC,), True),
    "MapGrid.build": (lambda uv, d: avgeom.MapGrid(CAM, uv, d, SETUP)(torch.as_tensor(GCC)),
                      (avgeom.image_grid(360, 288, 60.0).numpy(), np.array([2.0])), None),
    "stgcf": (lambda g: avgeom.stgcf(g, GRID).maps, (GCC,), False),
    "stgcf.peak_uv": (lambda g: avgeom.stgcf(g, GRID).peak_uv, (GCC,), False),
    "vggcf": (lambda g, d: avgeom.vggcf(g, CAM, SETUP, d, (150, 100, 30, 30), (100, 50, 120, 120)).maps,
              (GCC, RIG.depths("seq24", "cam1").numpy()), False),
    "GCCStream": (_stream_window, (np.ascontiguousarray(np.hstack(list(FRAMES[:4, :, :320]))),), True),
    "StGCFStream": (_stream_stgcf, (np.ascontiguousarray(np.hstack(list(FRAMES[:, :, :320]))),), False),
}


def _convert(a: np.ndarray, kind: str, dtype: torch.dtype, device: str):
    a = np.asarray(a)
    if a.dtype.kind == "f":
        a = a.astype(np.float32 if dtype == torch.float32 else np.float64)
    return torch.as_tensor(a, device=device) if kind == "torch" else a




@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64], ids=["float32", "float64"])
@pytest.mark.parametrize("kind", ["numpy", "torch"])
@pytest.mark.parametrize("name", sorted(CASES))
def test_kind_dtype_and_device_follow_the_inputs(name, kind, dtype, device):
    fn, arrays, keeps_dtype = CASES[name]
    if kind == "numpy" and device != "cpu":
        pytest.skip("numpy arrays live on the CPU")
    out = fn(*(_convert(a, kind, dtype, device) for a in arrays))
    if name == "MapGrid.build":  # called on a tensor GCC: torch, on the grid's device
        assert isinstance(out, torch.Tensor)
        return
    if kind == "numpy":
        assert isinstance(out, np.ndarray), type(out)
        if keeps_dtype:
            assert out.dtype == (np.float32 if dtype == torch.float32 else np.float64)
    else:
        assert isinstance(out, torch.Tensor), type(out)
        assert out.device.type == device
        if keeps_dtype:
            assert out.dtype == dtype


@pytest.mark.parametrize("name", sorted(CASES))
def test_one_tensor_among_numpy_arguments_gives_torch(name):
    """Any tensor argument, in any position, makes the result torch (not only the first argument)."""
    fn, arrays, _ = CASES[name]
    if name == "MapGrid.build":
        return
    last = len(arrays) - 1
    out = fn(*(torch.as_tensor(np.asarray(a)) if i == last else np.asarray(a) for i, a in enumerate(arrays)))
    assert isinstance(out, torch.Tensor), type(out)


def test_numpy_mixed_with_a_tensor_requiring_grad_keeps_the_gradient():
    points = torch.as_tensor(POINTS).requires_grad_()
    value = avgeom.gcf_at(GCC, points, MICS, 16000.0)  # numpy GCC and mics, torch points
    assert isinstance(value, torch.Tensor) and value.requires_grad
    value.sum().backward()
    assert points.grad is not None and torch.isfinite(points.grad).all() and points.grad.abs().sum() > 0
    d = avgeom.tdoa(POINTS, torch.as_tensor(MICS).requires_grad_())
    assert isinstance(d, torch.Tensor) and d.requires_grad
