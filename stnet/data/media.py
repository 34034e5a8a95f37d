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
    """The channels of one or more wav files of equal rate and length, in file order, read on demand.

    fs: the rate (Hz) every file must have, e.g. the rig's; None: the first file's. A file that cannot be
    read, or holds a NaN or infinite sample in a window read, raises `DataFormatError` naming it.
    """

    def __init__(self, paths: Sequence[Path], fs: int | None = None) -> None:
        if not paths:
            raise ValueError("paths: expected at least one wav file")
        infos = []
        for path in paths:
            try:
                infos.append(sf.info(str(path)))
            except (RuntimeError, sf.LibsndfileError) as exc:
                raise DataFormatError(path, f"not a readable sound file ({exc})") from None
        first = infos[0]
        rate, source = (first.samplerate, f"as in {paths[0].name}") if fs is None else (fs, "(the rig's)")
        for path, info in zip(paths, infos):
            if info.samplerate != rate:
                raise DataFormatError(path, f"sample rate {info.samplerate} Hz, expected {rate} Hz {source}; "
                                      "resample the audio")
            if info.frames != first.frames:
                raise DataFormatError(path, f"{info.frames} samples, expected {first.frames} as in {paths[0].name}")
            if info.channels < 1:
                raise DataFormatError(path, f"{info.channels} channels, expected at least one")
        self.paths = list(paths)
        self.channels = [int(info.channels) for info in infos]  # of each file, in file order
        self.fs = int(rate)
        self.num_channels = sum(self.channels)
        self.num_samples = int(first.frames)

    def _read_inside(self, start: int, stop: int) -> np.ndarray:
        out = np.empty((self.num_channels, stop - start), dtype=np.float32)
        row = 0
        for path, channels in zip(self.paths, self.channels):
            try:
                data = sf.read(str(path), frames=stop - start, start=start, dtype="float32", always_2d=True)[0]
            except (RuntimeError, sf.LibsndfileError) as exc:
                raise DataFormatError(path, f"cannot read samples {start}..{stop} ({exc})") from None
            if data.shape != (stop - start, channels):
                raise DataFormatError(path, f"truncated: read {data.shape[0]} of {stop - start} samples at {start}")
            bad = ~np.isfinite(data)
            if bad.any():
                k, c = np.argwhere(bad)[0]
                raise DataFormatError(path, f"sample {start + k} of channel {c} is {data[k, c]}: expected finite "
                                      "samples")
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
    """One image file per frame: `files[k]` is frame k, None where a frame is missing (reading it raises).

    A JPEG file must be whole: one cut short (no end-of-image marker) raises `DataFormatError`, although
    OpenCV would decode it with a grey lower part.
    """

    def __init__(self, folder: Path, files: Sequence[Path | None]) -> None:
        self.path = folder
        self.files = list(files)

    @classmethod
    def numbered(cls, folder: Path, files: Sequence[Path], count: int, first: int = 1) -> ImageFolderFrames:
        """`count` frames addressed by the number each file is named with (``000008.jpg``: number 8), number
        `first` being frame 0: a number without a file is a missing frame, not a shift of the later ones.
        A name that is no number, a number outside [first, first + count) or two files with one number
        raise `DataFormatError`."""
        frames: list[Path | None] = [None] * count
        for path in files:
            if not path.stem.isdigit():
                raise DataFormatError(path, "expected a frame number as the file name, e.g. 000001.jpg")
            k = int(path.stem) - first
            if not 0 <= k < count:
                raise DataFormatError(path, f"frame number {int(path.stem)} outside {first}..{first + count - 1}, "
                                      f"the {count} frames the timings list")
            if frames[k] is not None:
                raise DataFormatError(path, f"frame number {int(path.stem)} also names {frames[k]}")
            frames[k] = path
        return cls(folder, frames)

    def __len__(self) -> int:
        return len(self.files)

    def _read(self, index: int) -> np.ndarray:
        path = self.files[index]
        if path is None:
            raise DataFormatError(self.path, f"frame {index}: its image file is missing")
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise DataFormatError(path, f"cannot read ({exc.strerror})") from None
        if path.suffix.lower() in (".jpg", ".jpeg"):
            _check_jpeg(path, data)
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR) if data else None
        if image is None:
            raise DataFormatError(path, "not a readable image")
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def _check_jpeg(path: Path, data: bytes) -> None:
    """Raise unless `data` starts with the JPEG start-of-image marker and ends (zero padding aside) with
    its end-of-image marker."""
    if not data.startswith(b"\xff\xd8"):
        raise DataFormatError(path, "not a JPEG file (no start-of-image marker)")
    if not data.rstrip(b"\x00").endswith(b"\xff\xd9"):
        raise DataFormatError(path, "truncated JPEG: no end-of-image marker (the file was cut short)")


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
