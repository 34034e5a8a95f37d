"""Audio only: the peak of the full-image stGCF (the paper's AO), on the camera's depth planes or with
continuous depth (the peak refined in 3D next to its camera ray and smoothed by a 3D Kalman filter)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from avgeom import STGCF, AcousticSetup, Camera, GCCStream, MapGrid, Selection, StGCFStream, image_grid

from ..data import Sequence
from ..depth import MOUTH_OFFSET_M, DepthTrack, pooled_gcc
from ..kalman import KalmanNoise
from ..tracks import Track
from ._audio import audio_track

AUDIO_ONLY = KalmanNoise(accel=0.01, sigma_audio=0.3, min_confidence=2.0)
"""The audio-only filter's noise levels: weak peaks used from confidence 2 (gated as the tracker's), a
slow motion and a weak audio point, chosen on validation scenes (stop 31; docs/evaluation.md)."""


def track_stgcf(sequence: Sequence, cam: str, depths: Any, speaker: str = "audio", depth: str = "ray",
                noise: KalmanNoise = AUDIO_ONLY) -> Track:
    """Audio-only: per video frame, the full-image stGCF (120 x 96 grid at `depths`, the 15 audio frames
    ending at the frame's time). Frames without 15 audio frames of recorded history are NaN, state
    "no-audio".

    depth "planes" (the paper's AO / stGCF): the peak pixel, 3D = that pixel at the peak's depth plane.
    depth "ray": the GCC of the 3 best frames pooled, the ray through the peak pixel searched
    (`stnet.depth.ray_depth`), the GCF peak next to it refined in 3D and fed to a 3D Kalman filter
    (`stnet.depth.DepthTrack`, audio only, `noise`); below the confidence threshold the filter holds its
    track (state "no-depth"). 3D = the filtered source (the mouth); uv = its projection raised by the
    mouth-to-face offset, the image position a face tracker reports."""
    if depth not in ("ray", "planes"):
        raise ValueError(f"depth: expected 'ray' or 'planes' (the paper), got {depth!r}")
    camera = sequence.rig.cameras[cam]
    setup = AcousticSetup.from_rig(sequence.rig)
    stream = GCCStream(setup)
    grid = MapGrid(camera, image_grid(camera.width, camera.height), depths, setup)
    full = StGCFStream(stream, grid, selection=STGCF if depth == "planes" else Selection(m2=3))
    track3d = DepthTrack(camera, setup, sequence.rig.source_box, noise=noise, ray_measures=False)

    def locate(newest: int) -> tuple[Any, Any, str]:
        res = full.at_audio_frame(newest)
        if depth == "planes":
            xyz = camera.backproject(res.peak_uv, torch.tensor(res.depth, dtype=torch.float64))
            return res.peak_uv.numpy(), xyz.numpy(), "track"
        pooled = pooled_gcc(stream.window(newest, full.m1), full.m1 - 1 - res.t)
        f = stream.framing
        return filtered_estimate(track3d, camera, pooled, res.peak_uv, (newest * f.hop + f.length) / f.fs)

    return audio_track(sequence, cam, stream, full.m1, locate, speaker)


def filtered_estimate(track3d: DepthTrack, camera: Camera, gcc: torch.Tensor, peak_uv: Any,
                      t: float) -> tuple[np.ndarray, np.ndarray, str]:
    """One frame of the "ray" audio-only estimate: the audio-only `track3d` updated with the pooled GCC
    (1, P, width), the stGCF peak pixel (2,) and the time t s; (uv (2,) px: the filtered source raised by
    the mouth-to-face offset, xyz (3,) m: the source, state "track", or "no-depth" where the audio was not
    trusted)."""
    xyz, _, trusted = track3d.update(gcc, peak_uv, t)
    uv = camera.project(torch.from_numpy(xyz + np.array([0.0, 0.0, -MOUTH_OFFSET_M])))
    return uv.numpy(), xyz, "track" if trusted else "no-depth"

