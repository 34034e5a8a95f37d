"""Static checks of the array contract's types: run by mypy in `make test` (not by pytest).

Each `assert_type` fails the type check if a public signature stops telling which kind it returns.
"""

from __future__ import annotations

from typing import assert_type

import numpy as np
import torch

import avgeom

rig = avgeom.load_rig("av16.3")
cam = rig.cameras["cam1"]
setup = avgeom.AcousticSetup.from_rig(rig)
points_np, points_t = np.zeros((4, 3)), torch.zeros(4, 3)
mics_np, mics_t = np.zeros((16, 3)), torch.zeros(16, 3)
gcc_np, gcc_t = np.zeros((15, 120, 97)), torch.zeros(15, 120, 97)

assert_type(avgeom.tdoa(points_np, mics_np), np.ndarray)
assert_type(avgeom.tdoa(points_t, mics_np), torch.Tensor)
assert_type(avgeom.tdoa(points_np, mic_positions=mics_t), torch.Tensor)
assert_type(avgeom.gcc_phat(np.zeros((2, 16, 640))), np.ndarray)
assert_type(avgeom.gcc_phat(torch.zeros(2, 16, 640)), torch.Tensor)
assert_type(avgeom.gcf_at(gcc_np, points_t, mics_np, 16000.0), torch.Tensor)
assert_type(avgeom.gcf_at(gcc_np, points_np, mics_np, 16000.0), np.ndarray)
assert_type(avgeom.gcf_fractional(gcc_t, np.zeros((4, 120))), torch.Tensor)
assert_type(avgeom.room_mask(points_np, rig.source_box), torch.Tensor)
assert_type(avgeom.room_mask(points_np, (np.zeros(3), np.ones(3))), np.ndarray)
assert_type(avgeom.room_grid(np.zeros(3), np.ones(3)), np.ndarray)
assert_type(cam.project(points_np), np.ndarray)
assert_type(cam.project(points_t), torch.Tensor)
assert_type(cam.backproject(np.zeros((4, 2)), torch.ones(4)), torch.Tensor)
assert_type(cam.depth_planes(np.zeros((4, 2)), np.ones(3)), np.ndarray)
grid = avgeom.MapGrid(cam, avgeom.image_grid(360, 288), rig.depths("seq24", "cam1"), setup)
assert_type(grid(gcc_np), np.ndarray)
assert_type(avgeom.stgcf(gcc_t, grid), avgeom.AcousticMaps[torch.Tensor])
assert_type(avgeom.stgcf(gcc_np, grid).maps, np.ndarray)
assert_type(avgeom.image_grid(360, 288), torch.Tensor)
