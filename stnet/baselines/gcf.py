"""Audio only, the paper's plain "GCF" localisation: the 3D peak of one audio frame's GCF over the room."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from avgeom import AcousticSetup, GCCStream, GCFOperator, room_grid

from ..data import Sequence
from ..tracks import Track
from ._audio import audio_track


def track_gcf3d(sequence: Sequence, cam: str, step: float = 0.1, speaker: str = "audio") -> Track:
    """Audio-only, plain GCF in 3D (the paper's "GCF" localisation row): per video frame, the GCF of the
    newest 40 ms audio frame (no temporal window, no depth planes) on a `step`-metre lattice filling the
    rig's room box; xyz = its peak, uv = the peak projected into `cam`. A peak the camera cannot image
    (behind it or beyond its lens model) has uv NaN, state "not-imaged"; no audio yet: "no-audio"."""
    camera = sequence.rig.cameras[cam]
    setup = AcousticSetup.from_rig(sequence.rig)
    stream = GCCStream(setup, history=1)
    points = room_grid(*sequence.rig.source_box, step)
    field = GCFOperator(setup.lag_index(points), setup.width, setup.mask(points))

    def locate(newest: int) -> tuple[Any, Any, str]:
        values = field(stream.frames(torch.tensor([newest])), torch.float64)[0]
        peak = points.reshape(-1, 3)[int(values.argmax())]
        uv = camera.project(peak).numpy()
        return uv, peak.numpy(), "track" if np.isfinite(uv).all() else "not-imaged"

    return audio_track(sequence, cam, stream, 1, locate, speaker)
