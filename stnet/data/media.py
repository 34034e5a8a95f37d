"""Audio and video sources, read lazily (wav channels, audio in memory, image folders, video files), and
their writers.

Audio is float32 in [-1, 1). 16-bit PCM is written as ``clip(rint(32768 x), -32768, 32767)`` and read
as ``int / 32768``, so a signal of multiples of 1/32768 survives a round trip exactly (libsndfile's own
scale). Frames are RGB uint8 (H, W, 3); on disk they are JPEG (lossy) in OpenCV's BGR order.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence
from pathlib import Path

import cv2
import numpy as np
import soundfile as sf

from .files import DataFormatError

PCM16_SCALE = 32768.0
"""16-bit PCM full scale: sample value = round(x * 32768)."""


class AudioSource(ABC):
    """Multichannel audio read lazily: float32 (channels, samples) in [-1, 1]."""

    fs: int
    num_channels: int
    num_samples: int

    def read(self, start: int, stop: int) -> np.ndarray:
        """Samples [start, stop) of every channel, (channels, stop - start) float32; zeros outside the
        recording (before 0 or after the end), so callers may ask for any window."""
        start, stop = int(start), int(stop)
        if stop < start:
            raise ValueError(f"read: expected start <= stop, got {start}, {stop}")
        out = np.zeros((self.num_channels, stop - start), dtype=np.float32)
        lo, hi = max(start, 0), min(stop, self.num_samples)
        if lo < hi:
            out[:, lo - start:hi - start] = self._read_inside(lo, hi)
        return out

    @abstractmethod
    def _read_inside(self, start: int, stop: int) -> np.ndarray:
        """Samples [start, stop), 0 <= start < stop <= num_samples: (channels, stop - start) float32."""


class WavAudio(AudioSource):
    """The channels of one or more wav files of equal rate and length, in file order, read on demand."""

    def __init__(self, paths: Sequence[Path]) -> None:
        if not paths:
            raise ValueError("paths: expected at least one wav file")
        infos = []
        for path in paths:
            try:
                infos.append(sf.info(str(path)))
            except (RuntimeError, sf.LibsndfileError) as exc:
                raise DataFormatError(path, f"not a readable sound file ({exc})") from None
        first = infos[0]
        for path, info in zip(paths, infos):
            if info.samplerate != first.samplerate:
                raise DataFormatError(path, f"sample rate {info.samplerate} Hz, expected {first.samplerate} Hz "
                                      f"as in {paths[0].name}")
            if info.frames != first.frames:
                raise DataFormatError(path, f"{info.frames} samples, expected {first.frames} as in {paths[0].name}")
        self.paths = list(paths)
        self._channels = [info.channels for info in infos]
        self.fs = int(first.samplerate)
        self.num_channels = sum(self._channels)
        self.num_samples = int(first.frames)

    def _read_inside(self, start: int, stop: int) -> np.ndarray:
        out = np.empty((self.num_channels, stop - start), dtype=np.float32)
        row = 0
        for path, channels in zip(self.paths, self._channels):
            data = sf.read(str(path), frames=stop - start, start=start, dtype="float32", always_2d=True)[0]
            if data.shape[0] != stop - start:
                raise DataFormatError(path, f"truncated: read {data.shape[0]} of {stop - start} samples at {start}")
            out[row:row + channels] = data.T
            row += channels
        return out


class ArrayAudio(AudioSource):
    """Audio held in memory, (channels, samples) float32, with the `AudioSource` window semantics."""

    def __init__(self, samples: np.ndarray, fs: int) -> None:
        x = np.asarray(samples, dtype=np.float32)
        if x.ndim != 2:
            raise ValueError(f"samples: expected shape (channels, samples), got {x.shape}")
        self.samples, self.fs = x, int(fs)
        self.num_channels, self.num_samples = x.shape

    def _read_inside(self, start: int, stop: int) -> np.ndarray:
        return self.samples[:, start:stop]


def quantize_pcm16(x: np.ndarray, name: str = "audio") -> np.ndarray:
    """Float samples in [-1, 1] -> int16 PCM, ``clip(rint(32768 x))``. Raises on NaN or |x| > 1."""
    x = np.asarray(x)
    if not np.isfinite(x).all():
        raise ValueError(f"{name}: contains NaN or infinite samples")
    if x.size and np.abs(x).max() > 1.0:
        raise ValueError(f"{name}: samples must lie in [-1, 1] for 16-bit PCM, got max |x| = {np.abs(x).max():g}")
    return np.clip(np.rint(x.astype(np.float64) * PCM16_SCALE), -32768, 32767).astype(np.int16)


def write_pcm16(path: Path, x: np.ndarray, fs: int) -> None:
    """Write samples (N,) or (N, channels) in [-1, 1] as a 16-bit PCM wav file at `fs` Hz."""
    sf.write(str(path), quantize_pcm16(x, path.name), int(fs), subtype="PCM_16", format="WAV")


class FrameSource(ABC):
    """Video frames of one camera, read from disk by index: RGB uint8 (H, W, 3)."""

    path: Path

    @abstractmethod
    def __len__(self) -> int: ...

    @abstractmethod
    def _read(self, index: int) -> np.ndarray: ...

    def __getitem__(self, index: int) -> np.ndarray:
        if not 0 <= index < len(self):
            raise IndexError(f"{self.path}: frame {index} out of range [0, {len(self)})")
        return self._read(int(index))

    def close(self) -> None:  # noqa: B027 (optional hook: only sources that hold files override it)
        """Release open files (a no-op for image folders)."""


class ImageFolderFrames(FrameSource):
    """One image file per frame, in the given order."""

    def __init__(self, folder: Path, files: Sequence[Path]) -> None:
        self.path = folder
        self.files = list(files)

    def __len__(self) -> int:
        return len(self.files)

    def _read(self, index: int) -> np.ndarray:
        image = cv2.imread(str(self.files[index]), cv2.IMREAD_COLOR)
        if image is None:
            raise DataFormatError(self.files[index], "not a readable image")
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


class VideoFileFrames(FrameSource):
    """Frames of a video file through OpenCV, decoded on demand; reading in order avoids seeks."""

    def __init__(self, path: Path) -> None:
        self.path = path
        capture = self._open()
        self._count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        capture.release()
        self._capture: cv2.VideoCapture | None = None
        self._next = 0

    def _open(self) -> cv2.VideoCapture:
        capture = cv2.VideoCapture(str(self.path))
        if not capture.isOpened():
            raise DataFormatError(self.path, "OpenCV cannot open this video file")
        return capture

    def __len__(self) -> int:
        return self._count

    def _read(self, index: int) -> np.ndarray:
        if self._capture is None:
            self._capture, self._next = self._open(), 0
        if index != self._next:
            self._capture.set(cv2.CAP_PROP_POS_FRAMES, index)
        ok, image = self._capture.read()
        if not ok:
            raise DataFormatError(self.path, f"cannot decode frame {index} of {self._count}")
        self._next = index + 1
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None


def _bgr_frames(frames: Iterable[np.ndarray], size: tuple[int, int], where: str) -> Iterable[np.ndarray]:
    """Check RGB uint8 frames of `size` (width, height) and yield them in OpenCV's BGR order."""
    width, height = size
    for k, frame in enumerate(frames):
        a = np.asarray(frame)
        if a.dtype != np.uint8 or a.shape != (height, width, 3):
            raise ValueError(f"{where} frame {k}: expected RGB uint8 of shape ({height}, {width}, 3), "
                             f"got {a.dtype} {a.shape}")
        yield np.ascontiguousarray(a[..., ::-1])


def write_image_folder(folder: Path, frames: Iterable[np.ndarray], size: tuple[int, int], where: str,
                       quality: int) -> int:
    """Write frames as `folder/000001.jpg`, `000002.jpg`, ... (1-based); returns the number written."""
    folder.mkdir(parents=True)
    count = 0
    for count, image in enumerate(_bgr_frames(frames, size, where), start=1):
        ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])
        if not ok:
            raise RuntimeError(f"{where} frame {count - 1}: JPEG encoding failed")
        (folder / f"{count:06d}.jpg").write_bytes(data.tobytes())
    return count


def write_video_file(path: Path, frames: Iterable[np.ndarray], fps: float, size: tuple[int, int], where: str,
                     quality: int) -> int:
    """Write frames as a Motion-JPEG avi with OpenCV's own encoder (deterministic bytes)."""
    writer = cv2.VideoWriter(str(path), cv2.CAP_OPENCV_MJPEG, cv2.VideoWriter_fourcc(*"MJPG"), float(fps), size)
    if not writer.isOpened():
        raise RuntimeError(f"{path}: OpenCV cannot write a Motion-JPEG avi here")
    writer.set(cv2.VIDEOWRITER_PROP_QUALITY, quality)
    count = 0
    try:
        for image in _bgr_frames(frames, size, where):
            writer.write(image)
            count += 1
    finally:
        writer.release()
    return count
