"""The sequence interface every reader (AV16.3, CAV3D, synthetic) provides.

Clock: one per sequence, the audio clock. t = 0 s is audio sample 0; a camera's video frame k is at
`frame_times(cam)[k]` seconds on that clock (so a camera's audio/video offset is `frame_times(cam)[0]`
when the frames are regular). Pixels are 0-based, (u, v) = (column, row). World coordinates are the
rig's, metres.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from torch import Tensor

from avgeom import Rig

from .media import AudioSource, FrameSource


@dataclass
class GroundTruth:
    """One person seen by one camera, one row per video frame of that camera. NaN = unknown."""

    mouth3d: np.ndarray  # (F, 3) world metres
    mouth2d: np.ndarray  # (F, 2) pixels
    face_box: np.ndarray  # (F, 4) x, y, w, h pixels: top-left corner, width, height
    visible: np.ndarray  # (F,) bool: the mouth is inside the image and not occluded (False if unknown)
    speaking: np.ndarray  # (F,) float: 1 speaking, 0 silent, NaN unknown

    def __post_init__(self) -> None:
        n = len(self.mouth3d)
        shapes = {"mouth3d": (n, 3), "mouth2d": (n, 2), "face_box": (n, 4), "visible": (n,), "speaking": (n,)}
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"GroundTruth.{name}: expected shape {shape}, got {np.shape(getattr(self, name))}")


class Sequence(ABC):
    """A recording: rig, per-camera video frames with timestamps, audio, and ground truth."""

    name: str
    rig: Rig
    cameras: list[str]
    audio: AudioSource

    @abstractmethod
    def frame_times(self, cam: str) -> np.ndarray:
        """(F,) seconds on the audio clock of each video frame of `cam`."""

    @abstractmethod
    def frame(self, cam: str, index: int) -> np.ndarray:
        """Video frame `index` of `cam`, (H, W, 3) uint8 RGB, read from disk on demand."""

    @abstractmethod
    def truth(self, cam: str) -> dict[str, GroundTruth]:
        """Ground truth per person id for `cam` (empty when the sequence has none)."""

    def num_frames(self, cam: str) -> int:
        return len(self.frame_times(cam))

    def frame_at(self, cam: str, t: float) -> tuple[int, np.ndarray]:
        """The latest frame of `cam` at or before time `t` (seconds): (index, image)."""
        times = self.frame_times(cam)
        index = int(np.searchsorted(times, t + 1e-9, side="right")) - 1
        if index < 0:
            raise IndexError(f"{self.name} {cam}: no video frame at or before t = {t:.3f} s")
        return index, self.frame(cam, index)

    def offset(self, cam: str) -> float:
        """Seconds on the audio clock of the first video frame of `cam` (the reference's audio lag)."""
        return float(self.frame_times(cam)[0])

    def close(self) -> None:  # noqa: B027 (optional hook: only sequences that hold files override it)
        """Release open files (video decoders); the sequence stays usable and reopens them on demand."""

    def __enter__(self) -> Sequence:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class StoredSequence(Sequence):
    """A sequence on disk: audio, per-camera frame sources and times, and ground truth loaded on first use.

    Readers build one; `truth_loader(cam)` parses that camera's ground truth files (called once per camera).
    """

    def __init__(
        self,
        name: str,
        rig: Rig,
        audio: AudioSource,
        times: Mapping[str, np.ndarray],
        videos: Mapping[str, FrameSource],
        truth_loader: Callable[[str], dict[str, GroundTruth]],
        info: dict | None = None,
    ) -> None:
        if set(times) != set(videos):
            raise ValueError(f"times, videos: expected the same cameras, got {sorted(times)} and {sorted(videos)}")
        self.name, self.rig, self.audio = name, rig, audio
        self.cameras = list(times)
        self.info = dict(info or {})
        self._times = {cam: np.asarray(t, dtype=np.float64) for cam, t in times.items()}
        self._videos = dict(videos)
        self._truth_loader = truth_loader
        self._truth: dict[str, dict[str, GroundTruth]] = {}

    def _camera(self, cam: str) -> str:
        if cam not in self._times:
            raise KeyError(f"{self.name}: no camera {cam!r}; cameras: {', '.join(self.cameras)}")
        return cam

    def frame_times(self, cam: str) -> np.ndarray:
        return self._times[self._camera(cam)]

    def frame(self, cam: str, index: int) -> np.ndarray:
        return self._videos[self._camera(cam)][index]

    def truth(self, cam: str) -> dict[str, GroundTruth]:
        if self._camera(cam) not in self._truth:
            self._truth[cam] = self._truth_loader(cam)
        return self._truth[cam]

    def close(self) -> None:
        for video in self._videos.values():
            video.close()

    def __repr__(self) -> str:
        frames = ", ".join(f"{cam}: {len(t)}" for cam, t in self._times.items())
        return (f"{type(self).__name__}({self.name!r}, frames {{{frames}}}, audio {self.audio.num_channels} ch "
                f"x {self.audio.num_samples} at {self.audio.fs} Hz)")


def default_depths(sequence: Sequence, cam: str) -> Tensor:
    """The rig's depth list (D,) metres for the sequence and camera (`avgeom.Rig.depths`: AV16.3's
    per-sequence lists; other AV16.3-rig sequences, e.g. simulated, get seq24's). A rig without depth
    lists: raise, asking for `depths`."""
    return sequence.rig.depths(sequence.name, cam)
