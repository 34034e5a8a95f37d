"""Physical check: stGCF on signals from a room-acoustics simulator (pyroomacoustics), not from our own model.

The AV16.3 arrays in an AV16.3-sized anechoic room; a white-noise source on one of a camera's depth planes
(the paper's depth lists, seq24), 20 dB SNR. The median stGCF peak error must stay within 8 px (one
sample of lag is about 10 px in the image at these distances), and the fractional-delay GCF (GCC
upsampled 4 x, a quarter-sample lag grid) on the same signals must be no worse (pooled over the cameras).
The simulator's speed of sound is the model's 340 m/s, so the check measures the algorithm, not a
mismatch of c (docs/acoustics.md reports both).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from avgeom import AcousticSetup, Framing, MapGrid, image_grid, stgcf
from avgeom.roomsim import simulate
from tests._signals import sources_in_view

SOURCES = 24
"""Sources per camera."""


@pytest.fixture(scope="module")
def peak_errors(rig) -> dict[str, np.ndarray]:
    """Per camera: (SOURCES, 2) stGCF peak errors in pixels, integer lags then fractional delays."""
    setups = [AcousticSetup.from_rig(rig), AcousticSetup.from_rig(rig, upsample=4)]
    framing = Framing.from_seconds(rig.fs)
    out = {}
    for camera, cam in rig.cameras.items():
        depths = rig.depths("seq24", camera)
        grids = [MapGrid(cam, image_grid(cam.width, cam.height), depths, s) for s in setups]
        errors = []
        for n, (uv, _, p) in enumerate(sources_in_view(cam, depths, rig.source_box, SOURCES, seed=7)):
            noise = np.random.default_rng(n).standard_normal(framing.hop * 16 + framing.length)
            x = simulate(noise, p, rig.mics.positions.numpy(), rig.fs, snr_db=20, seed=n)
            frames = framing.frames(torch.from_numpy(x))[-15:]
            errors.append([np.linalg.norm(stgcf(s.gcc(frames), g).peak_uv.numpy() - uv) for s, g in zip(setups, grids)])
        out[camera] = np.array(errors)
        print(f"{camera}: median stGCF peak error {np.median(out[camera][:, 0]):.2f} px, "
              f"fractional-delay {np.median(out[camera][:, 1]):.2f} px")
    return out


@pytest.mark.parametrize("camera", ["cam1", "cam2", "cam3"])
def test_median_stgcf_peak_error_within_8_px(peak_errors, camera):
    assert np.median(peak_errors[camera][:, 0]) <= 8.0


def test_fractional_delay_gcf_is_no_worse(peak_errors):
    pooled = np.concatenate(list(peak_errors.values()))  # 3 x SOURCES: the median of 24 is too noisy
    integer, fractional = np.median(pooled, axis=0)
    print(f"all cameras: median stGCF peak error {integer:.2f} px, fractional-delay {fractional:.2f} px")
    assert fractional <= integer
    for errors in peak_errors.values():
        assert np.median(errors[:, 1]) <= 8.0
