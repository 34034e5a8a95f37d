"""Tiny synthetic sequences on the AV16.3 rig for the tests of the tracker, the commands, the baselines and
training: `BlobSequence` (coloured blobs moving over a textured background, heard by the arrays as white
noise from the first blob's start, exact delays) and `MovingFaceSequence` (one face-like ellipse whose
noise moves with it, for training samples)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import cv2
import numpy as np
import torch

import avgeom
from stnet.data.media import ArrayAudio
from stnet.data.sequence import GroundTruth, Sequence
from tests._signals import delayed_noise

FPS, FS, CAM = 25.0, 16000, "cam1"
RADIUS = 14
DEPTHS = avgeom.load_rig("av16.3").depths("seq08", CAM)


def folder_digest(folder: Path) -> str:
    """SHA-256 over every file's relative path and bytes below `folder`, in sorted order: same bytes, same
    digest (the simulator's same-seed checks)."""
    h = hashlib.sha256()
    for f in sorted(folder.rglob("*")):
        if f.is_file():
            h.update(f.relative_to(folder).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()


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


class MovingFaceSequence(Sequence):
    """For training: a red ellipse (the face, 30 x 36 px boxes) moving across cam1 of the AV16.3 rig
    2.55 m away, on a random coloured background, and 16-channel noise emitted from it as it moves
    (integer delays per microphone); `faces=False` drops the face boxes."""

    def __init__(self, name: str = "blob", frames: int = 12, seed: int = 0, faces: bool = True) -> None:
        rig = avgeom.load_rig("av16.3")
        self.name, self.rig, self.cameras = name, rig, ["cam1"]
        cam = rig.cameras["cam1"]
        rng = np.random.default_rng(seed)
        self._times = 0.4 + np.arange(frames) / 25
        u = np.linspace(150, 190, frames) + rng.uniform(-3, 3, frames)
        v = 140 + 20 * np.sin(np.linspace(0, 3, frames))
        uv = torch.tensor(np.stack([u, v], 1))
        p = cam.backproject(uv, torch.full((frames,), 2.55, dtype=torch.float64)).numpy()
        self.boxes = np.stack([u - 15, v - 18, np.full(frames, 30.0), np.full(frames, 36.0)], 1)
        self._truth = GroundTruth(p, uv.numpy(), self.boxes if faces else np.full((frames, 4), np.nan),
                                  np.ones(frames, bool), np.ones(frames))
        self._bg = cv2.resize(rng.integers(40, 120, (9, 12, 3)).astype(np.uint8), (cam.width, cam.height))
        n = int((self._times[-1] + 0.1) * rig.fs)
        src = rng.standard_normal(n + 2000).astype(np.float32) * 0.1
        dist = np.linalg.norm(p[:, None, :] - rig.mics.positions.numpy()[None], axis=-1)  # (F, M) metres
        frame_of = np.clip(np.searchsorted(self._times, np.arange(n) / rig.fs), 0, frames - 1)
        lag = np.rint(dist[frame_of] / 340.0 * rig.fs).astype(int)
        self.audio = ArrayAudio(src[np.arange(n)[:, None] - lag + 1000].T, rig.fs)

    def frame_times(self, cam: str) -> np.ndarray:
        return self._times

    def frame(self, cam: str, index: int) -> np.ndarray:
        img = self._bg.copy()
        x, y, w, h = self.boxes[index]
        centre = (round(x + w / 2), round(y + h / 2))
        return cv2.ellipse(img, centre, (round(w / 2), round(h / 2)), 0, 0, 360, (220, 60, 50), -1)

    def truth(self, cam: str) -> dict[str, GroundTruth]:
        return {"person1": self._truth}
