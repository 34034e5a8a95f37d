"""Audio only, the paper's AO: the peak of the full-image stGCF on the camera's depth planes."""

from __future__ import annotations

from typing import Any

import torch

from avgeom import AcousticSetup, GCCStream, MapGrid, StGCFStream, image_grid

from ..data import Sequence
from ..tracks import Track
from ._audio import audio_track


def track_stgcf(sequence: Sequence, cam: str, depths: Any, speaker: str = "audio") -> Track:
    """Audio-only (the paper's AO / stGCF): per video frame, the peak pixel of the full-image stGCF
    (120 x 96 grid at `depths`, the 15 audio frames ending at the frame's time); 3D = that pixel at the
    peak's depth. Frames without 15 audio frames of recorded history are NaN, state "no-audio"."""
    camera = sequence.rig.cameras[cam]
    setup = AcousticSetup.from_rig(sequence.rig)
    stream = GCCStream(setup)
    full = StGCFStream(stream, MapGrid(camera, image_grid(camera.width, camera.height), depths, setup))

    def locate(newest: int) -> tuple[Any, Any, str]:
        res = full.at_audio_frame(newest)
        xyz = camera.backproject(res.peak_uv, torch.tensor(res.depth, dtype=torch.float64))
        return res.peak_uv.numpy(), xyz.numpy(), "track"

    return audio_track(sequence, cam, stream, full.m1, locate, speaker)
