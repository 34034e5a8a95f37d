"""A tiny synthetic sequence for tracker and command tests: coloured blobs moving over a textured
background, heard by the AV16.3 arrays as white noise from the first blob's position (exact delays)."""

from __future__ import annotations

import numpy as np
import torch
from _signals import delayed_noise

import avgeom
from stnet.data.media import ArrayAudio
from stnet.data.sequence import GroundTruth, Sequence

FPS, FS, CAM = 25.0, 16000, "cam1"
RADIUS = 14
DEPTHS = avgeom.load_rig("av16.3").depths("seq08", CAM)


class BlobSequence(Sequence):
    """Blobs (one per person) moving by `velocity` px/frame from `starts`; frames at offset + k / FPS s.
    `bad` frames raise on reading; the audio lasts `audio_s` seconds."""

    def __init__(self, rig: avgeom.Rig, frames: int = 6, starts: tuple = ((150.0, 120.0), (240.0, 150.0)),
                 velocity: tuple = (2.0, 1.0), offset: float = 0.4, audio_s: float | None = None,
                 bad: tuple[int, ...] = ()) -> None:
        self.name, self.rig, self.cameras = "blobs", rig, [CAM]
        cam = rig.cameras[CAM]
        self.size = (cam.height, cam.width)
        self.times = offset + np.arange(frames) / FPS
        k = np.arange(frames)[:, None, None]
        self.centres = np.asarray(starts)[None] + k * np.asarray(velocity)  # (F, persons, 2)
        self.bad = set(bad)
        source = cam.backproject(torch.tensor(starts[0], dtype=torch.float64), torch.tensor(2.5, dtype=torch.float64))
        delays = np.linalg.norm(rig.mics.positions.numpy() - source.numpy(), axis=1) / 340.0 * FS
        n = int(FS * (self.times[-1] + 0.1) if audio_s is None else FS * audio_s)
        self.audio = ArrayAudio(0.1 * delayed_noise(delays - delays.min(), max(n, 1), seed=1), FS)

    def frame_times(self, cam: str) -> np.ndarray:
        return self.times

    def frame(self, cam: str, index: int) -> np.ndarray:
        if index in self.bad:
            raise OSError(f"frame {index}: corrupt")
        h, w = self.size
        v, u = np.mgrid[0:h, 0:w]
        image = np.stack([u * 200 // w, v * 200 // h, (u + v) % 32 * 4], -1).astype(np.uint8)
        colours = ((230, 40, 40), (40, 220, 60))
        for (cu, cv), colour in zip(self.centres[index], colours):
            image[(u - cu) ** 2 + (v - cv) ** 2 <= RADIUS**2] = colour
        return image

    def truth(self, cam: str) -> dict[str, GroundTruth]:
        n = len(self.times)
        out = {}
        for p in range(self.centres.shape[1]):
            c = self.centres[:, p]
            box = np.concatenate([c - RADIUS, np.full((n, 2), 2.0 * RADIUS)], 1)
            out[f"person{p + 1}"] = GroundTruth(np.full((n, 3), np.nan), c, box, np.ones(n, bool), np.ones(n))
        return out
