"""The AV16.3 layout: read a user's copy of the corpus, and write synthetic scenes the same way.

Files of sequence ``<seq>`` (anywhere under its folder; base names must be unique), with c the camera
number (``cam<c>``), p the person number (``person<p>``), k = 1..8 the microphone of array a = 1, 2:

- `<seq>_array<a>_mic<k>.wav`: mono 16-bit PCM, channel 8 (a - 1) + k - 1 of the rig's microphones.
- `<seq>_cam<c>_jpg/img/*.jpg`: video frames, one image per frame in natural sort order (the writer names
  them 000001.jpg, 000002.jpg, ...); or `<seq>_cam<c>_divx_audio.avi`, the video as one file (read with
  OpenCV; the writer makes Motion-JPEG).
- `<seq>_timings_cam<c>`: one line `hh:mm:ss.ff s.ff n` per video frame. hh:mm:ss.ff is the frame's
  timecode with ff in **video frames** (25 Hz), not hundredths. Only the timecode is read; the writer puts
  the timecode's seconds with ff as two decimals in field 2 and the 1-based frame number in field 3.
- `<seq>-cam<c>-person<p>-interpolated-reprojected.mouthgt`: 2D mouth, `frame t flag x y` per annotated
  frame: frame 1-based, flag 1 when the mouth is in the field of view, x y 1-based pixels. Column 2 is
  not read (the writer puts the timecode in seconds).
- `<seq>-person<p>-interpolated.3dmouthgt`: 3D mouth, `t n x y z` per row: t seconds on the timecode
  clock, x y z world metres. Column 2 is not read (the writer puts n = 25 t).
- `<seq>_cam<c>-person<p>_GT2D.txt`: face box per frame (row k = frame k): `x y w h`, top-left corner
  1-based, `nan` when unknown. STNet's file, not the corpus's; `<seq>_cam<c>_GT2D.txt` is person 1's.
- `<seq>_cam<c>-person<p>_flags.csv` (**this project's addition**; the corpus has no such file): header
  `frame,visible,speaking`, one row per frame (1-based); visible 0/1 (in the image and not occluded),
  speaking 1/0/nan (nan: unknown).
- `<seq>_stnet.json` (**this project's addition**, written by `write_av163_sequence`): the rig
  (``"av16.3"``, or ``"calib"`` for a copy of the calibration folder's files in `<seq>/calib/`) and the
  audio start on the timecode clock.

Clock (the AV3T recipe): the audio starts at timecode 10 s, so a frame with timecode T is at T - 10 s on the
sequence's audio clock and the reference's audio lag of a camera is its first timecode - 10 s. Frame
times are read as exactly ``(n - 250) / 25`` for a timecode of n frames; 3D ground truth rows join the
frames of each camera by timecode (nearest 25 Hz frame). Pixels are 1-based on disk and 0-based in
memory: x, y are shifted by one in decimal arithmetic, so writing then reading gives the same float64.

Round trip: `read_av163_sequence(write_av163_sequence(...))` returns the same frame times (when they are
``(n - 250) / 25``, e.g. ``np.arange(first, first + F) / 25``), the same ground truth bit for bit, audio
quantised to 16 bits (``rint(32768 x) / 32768``) and JPEG-compressed frames. The 3D mouth is stored once
per person, so cameras' frames at the same instant share it. Same input, same bytes.
"""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

import avgeom
import calib
from avgeom import Rig

from .files import (
    DataFormatError,
    FileIndex,
    MissingFilesError,
    atomic_folder,
    format_float,
    format_shifted,
    natural_key,
    number,
    read_rows,
)
from .media import (
    FrameSource,
    ImageFolderFrames,
    VideoFileFrames,
    WavAudio,
    write_image_folder,
    write_pcm16,
    write_video_file,
)
from .sequence import GroundTruth, StoredSequence

AUDIO_START_S = 10.0
"""Timecode (seconds) at which the audio starts (AV3T's `af1_timestamp`)."""
MICS_PER_ARRAY = 8
FLAGS_HEADER = "frame,visible,speaking"
_TIMECODE = re.compile(r"(\d+):(\d\d):(\d\d)\.(\d\d)")


@dataclass(frozen=True)
class Av163Files:
    """File names of sequence `seq` (cameras and persons by number)."""

    seq: str

    def wav(self, channel: int) -> str:
        return f"{self.seq}_array{channel // MICS_PER_ARRAY + 1}_mic{channel % MICS_PER_ARRAY + 1}.wav"

    def timings(self, c: int) -> str:
        return f"{self.seq}_timings_cam{c}"

    def avi(self, c: int) -> str:
        return f"{self.seq}_cam{c}_divx_audio.avi"

    def jpg_folder(self, c: int) -> str:
        return f"{self.seq}_cam{c}_jpg"

    def mouth2d(self, c: int, p: int) -> str:
        return f"{self.seq}-cam{c}-person{p}-interpolated-reprojected.mouthgt"

    def mouth3d(self, p: int) -> str:
        return f"{self.seq}-person{p}-interpolated.3dmouthgt"

    def boxes(self, c: int, p: int | None) -> str:
        return f"{self.seq}_cam{c}_GT2D.txt" if p is None else f"{self.seq}_cam{c}-person{p}_GT2D.txt"

    def flags(self, c: int, p: int) -> str:
        return f"{self.seq}_cam{c}-person{p}_flags.csv"

    def info(self) -> str:
        return f"{self.seq}_stnet.json"


def _numbered(key: str, prefix: str, what: str) -> int:
    m = re.fullmatch(rf"{prefix}(\d+)", str(key))
    if not m:
        raise ValueError(f"{what}: expected names like '{prefix}1', got {key!r}")
    return int(m.group(1))


def _integer_fps(fps: float) -> int:
    if abs(fps - round(fps)) > 1e-9 or fps <= 0:
        raise ValueError(f"fps: timecodes count whole frames, so the frame rate must be an integer, got {fps}")
    return round(fps)


# --- timecodes ---------------------------------------------------------------------------------------------

def parse_timecode(text: str, fps: int = 25) -> int:
    """``hh:mm:ss.ff`` -> frames since 00:00:00.00, with ff a frame index (< fps), not hundredths."""
    m = _TIMECODE.fullmatch(text.strip())
    if not m:
        raise ValueError(f"timecode: expected hh:mm:ss.ff, got {text!r}")
    h, mi, s, ff = (int(g) for g in m.groups())
    if mi >= 60 or s >= 60 or ff >= fps:
        raise ValueError(f"timecode: {text!r} has minutes/seconds >= 60 or frames >= {fps}")
    return ((h * 60 + mi) * 60 + s) * fps + ff


def format_timecode(frames: int, fps: int = 25) -> str:
    """Frames since 00:00:00.00 -> ``hh:mm:ss.ff`` (ff in frames)."""
    if frames < 0:
        raise ValueError(f"timecode: expected a non-negative frame count, got {frames}")
    seconds, ff = divmod(int(frames), fps)
    return f"{seconds // 3600:02d}:{seconds // 60 % 60:02d}:{seconds % 60:02d}.{ff:02d}"


def read_timings(path: Path, fps: int = 25) -> np.ndarray:
    """Timecodes of a `<seq>_timings_cam<c>` file as frame counts (F,) int64, non-decreasing."""
    frames = []
    for line, fields in read_rows(path, 3):
        try:
            frames.append(parse_timecode(fields[0], fps))
        except ValueError as exc:
            raise DataFormatError(path, str(exc), line) from None
        number(path, line, "field 2", fields[1])
        number(path, line, "field 3", fields[2], int)
        if len(frames) > 1 and frames[-1] < frames[-2]:
            raise DataFormatError(path, f"timecode {fields[0]} goes back in time", line)
    if not frames:
        raise DataFormatError(path, "no timecodes")
    return np.asarray(frames, dtype=np.int64)


def write_timings(path: Path, frames: np.ndarray, fps: int = 25) -> None:
    lines = [f"{format_timecode(n, fps)} {n // fps}.{n % fps:02d} {k}\n" for k, n in enumerate(frames.tolist(), 1)]
    path.write_text("".join(lines))


# --- ground truth files ------------------------------------------------------------------------------------

def _frame_row(path: Path, line: int, text: str, num_frames: int, seen: set[int]) -> int:
    """0-based row of a 1-based frame-number field, checked against the frame count and duplicates."""
    k = int(number(path, line, "frame", text, int))
    if not 1 <= k <= num_frames:
        raise DataFormatError(path, f"frame {k} outside the video's frames 1..{num_frames}", line)
    if k in seen:
        raise DataFormatError(path, f"frame {k} appears twice", line)
    seen.add(k)
    return k - 1


def read_mouth2d(path: Path, num_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """2D mouth file -> (uv (F, 2) 0-based pixels, NaN where not annotated; in-view flag (F,) bool)."""
    uv = np.full((num_frames, 2), np.nan)
    in_view = np.zeros(num_frames, dtype=bool)
    seen: set[int] = set()
    for line, f in read_rows(path, 5):
        row = _frame_row(path, line, f[0], num_frames, seen)
        in_view[row] = number(path, line, "flag (column 3)", f[2]) != 0
        uv[row] = [number(path, line, name, text, delta=-1) for name, text in (("x", f[3]), ("y", f[4]))]
    return uv, in_view


def write_mouth2d(path: Path, uv: np.ndarray, in_view: np.ndarray, timecode_s: np.ndarray) -> None:
    rows = [f"{k + 1} {format_float(timecode_s[k])} {int(in_view[k])} {format_shifted(u, 1)} {format_shifted(v, 1)}\n"
            for k, (u, v) in enumerate(uv.tolist()) if np.isfinite([u, v]).all()]
    path.write_text("".join(rows))


def read_mouth3d(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """3D mouth file -> (t (R,) seconds on the timecode clock, xyz (R, 3) world metres)."""
    t, xyz = [], []
    for line, f in read_rows(path, 5):
        t.append(number(path, line, "time (column 1)", f[0]))
        xyz.append([number(path, line, name, text) for name, text in zip("xyz", f[2:5])])
    return np.asarray(t, dtype=np.float64), np.asarray(xyz, dtype=np.float64).reshape(-1, 3)


def write_mouth3d(path: Path, frames: np.ndarray, xyz: np.ndarray, fps: int) -> None:
    path.write_text("".join(f"{format_float(n / fps)} {n} {' '.join(map(format_float, p))}\n"
                            for n, p in zip(frames.tolist(), xyz.tolist())))


def read_boxes(path: Path, num_frames: int) -> np.ndarray:
    """Face-box file -> (F, 4) x y w h with 0-based x y; rows past the file's end are NaN."""
    boxes = np.full((num_frames, 4), np.nan)
    for k, (line, f) in enumerate(read_rows(path, 4)):
        if k >= num_frames:
            raise DataFormatError(path, f"more rows than the video's {num_frames} frames", line)
        boxes[k] = [number(path, line, name, text, delta=-1 if name in "xy" else 0)
                    for name, text in zip("xywh", f[:4])]
    return boxes


def write_boxes(path: Path, boxes: np.ndarray) -> None:
    path.write_text("".join(f"{format_shifted(x, 1)} {format_shifted(y, 1)} {format_float(w)} {format_float(h)}\n"
                            for x, y, w, h in boxes.tolist()))


def read_flags(path: Path, num_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Flags file -> (visible (F,) bool, speaking (F,) float); frames without a row: False, NaN."""
    visible = np.zeros(num_frames, dtype=bool)
    speaking = np.full(num_frames, np.nan)
    seen: set[int] = set()
    for line, f in read_rows(path, 3, header=FLAGS_HEADER):
        row = _frame_row(path, line, f[0], num_frames, seen)
        flag = number(path, line, "visible", f[1], int)
        if flag not in (0, 1):
            raise DataFormatError(path, f"visible: expected 0 or 1, got {f[1]!r}", line)
        visible[row] = bool(flag)
        speaking[row] = number(path, line, "speaking", f[2])
    return visible, speaking


def write_flags(path: Path, visible: np.ndarray, speaking: np.ndarray) -> None:
    rows = [f"{k},{int(v)},{format_float(s)}\n" for k, (v, s) in enumerate(zip(visible.tolist(), speaking.tolist()), 1)]
    path.write_text(FLAGS_HEADER + "\n" + "".join(rows))


# --- reader --------------------------------------------------------------------------------------------------

def read_av163_sequence(
    folder: str | Path,
    rig: str | Path | Rig | None = None,
    video: str = "auto",
    audio_start: float | None = None,
    name: str | None = None,
    drop_outside_room: bool | None = None,
) -> StoredSequence:
    """Open the AV16.3-layout sequence in `folder` (named after the folder unless `name` is given).

    `rig`: a Rig, a built-in name or a calibration folder; default the one `<seq>_stnet.json` names, else
    the built-in "av16.3". `video`: "jpg" (frame folders), "avi", or "auto" (frame folders when present).
    `audio_start`: timecode of audio sample 0, seconds (default 10, or the json's). `drop_outside_room`:
    treat 3D mouth rows outside `rig.room` as unknown (the corpus has garbage rows, e.g. seq25); default
    True for corpus folders and False for folders this project wrote.

    Checks that every file is present and consistent (all missing files are listed in one error) and
    reads only timecodes and audio headers; frames, audio windows and ground truth are read on demand.
    """
    folder = Path(folder)
    index = FileIndex(folder)
    name = name or folder.name
    files = Av163Files(name)
    info_path = index.find(files.info())
    info = _read_info(info_path) if info_path else {}
    if not isinstance(rig, Rig):
        rig = avgeom.load_rig(_rig_location(rig, info, info_path.parent if info_path else folder))
    fps = _integer_fps(rig.fps)
    start = float(info.get("audio_start_timecode_s", AUDIO_START_S) if audio_start is None else audio_start)
    start_frames = _whole_frames(start, fps, "audio_start")
    drop = info_path is None if drop_outside_room is None else drop_outside_room

    numbers = sorted(int(m.group(1)) for m in index.matching(rf"{re.escape(name)}_timings_cam(\d+)").values())
    cams = {f"cam{c}": c for c in numbers}
    missing = [] if cams else [files.timings(_numbered(cam, "cam", "rig camera")) for cam in rig.cameras]
    wavs = [index.find(files.wav(ch)) for ch in range(len(rig.mics))]
    missing += [files.wav(ch) for ch, p in enumerate(wavs) if p is None]
    videos = {}
    for cam, c in cams.items():
        if cam not in rig.cameras:
            raise DataFormatError(index.find(files.timings(c)), f"the rig has no camera {cam} "
                                  f"(cameras: {', '.join(rig.cameras)})")
        source = _video_source(index, files, c, video)
        if source is None:
            missing.append(f"{files.jpg_folder(c)}/img/*.jpg or {files.avi(c)}")
        videos[cam] = source
    if missing:
        raise MissingFilesError(folder, missing)

    audio = WavAudio(wavs)
    timecodes = {cam: read_timings(index.find(files.timings(c)), fps) for cam, c in cams.items()}
    for cam, c in cams.items():
        if len(videos[cam]) != len(timecodes[cam]):
            raise DataFormatError(videos[cam].path, f"{len(videos[cam])} frames, but {files.timings(c)} has "
                                  f"{len(timecodes[cam])} timecodes")
    times = {cam: (tc - start_frames) / fps for cam, tc in timecodes.items()}
    loader = _TruthLoader(index, files, rig, cams, timecodes, fps, drop)
    info = {"layout": "av16.3", "folder": str(folder), "audio_start_timecode_s": start}
    return StoredSequence(name, rig, audio, times, {cam: videos[cam] for cam in times}, loader, info)


def _read_info(path: Path) -> dict:
    try:
        info = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataFormatError(path, f"not valid JSON ({exc})") from None
    if not isinstance(info, dict):
        raise DataFormatError(path, "expected a JSON object")
    return info


def _rig_location(rig: str | Path | None, info: dict, folder: Path) -> str | Path:
    if rig is not None:
        return rig
    stored = info.get("rig", "av16.3")
    return stored if stored.lower() in calib.BUILT_IN else folder / stored


def _whole_frames(seconds: float, fps: int, what: str) -> int:
    n = round(seconds * fps)
    if abs(n - seconds * fps) > 1e-6:
        raise ValueError(f"{what}: {seconds} s is not a whole number of 1/{fps} s video frames")
    return n


def _video_source(index: FileIndex, files: Av163Files, c: int, video: str) -> FrameSource | None:
    if video not in ("auto", "jpg", "avi"):
        raise ValueError(f"video: expected 'auto', 'jpg' or 'avi', got {video!r}")
    jpg = index.find(files.jpg_folder(c))
    if video in ("auto", "jpg") and jpg is not None and (jpg / "img").is_dir():
        images = sorted((jpg / "img").glob("*.jpg"), key=lambda p: natural_key(p.name))
        if images:
            return ImageFolderFrames(jpg / "img", images)
    avi = index.find(files.avi(c))
    if video in ("auto", "avi") and avi is not None:
        return VideoFileFrames(avi)
    return None


class _TruthLoader:
    """Parses one camera's ground truth files on demand (see the module docstring)."""

    def __init__(self, index: FileIndex, files: Av163Files, rig: Rig, cams: dict[str, int],
                 timecodes: dict[str, np.ndarray], fps: int, drop_outside_room: bool) -> None:
        self.index, self.files, self.rig, self.cams = index, files, rig, cams
        self.timecodes, self.fps, self.drop = timecodes, fps, drop_outside_room
        seq = re.escape(files.seq)
        self.per_camera = {(int(m.group(1)), int(m.group(2))) for pattern in (
            rf"{seq}-cam(\d+)-person(\d+)-interpolated-reprojected\.mouthgt",
            rf"{seq}_cam(\d+)-person(\d+)_GT2D\.txt", rf"{seq}_cam(\d+)-person(\d+)_flags\.csv")
            for m in index.matching(pattern).values()}
        self.per_camera |= {(int(m.group(1)), 1) for m in index.matching(rf"{seq}_cam(\d+)_GT2D\.txt").values()}
        self.with_3d = {int(m.group(1)) for m in index.matching(rf"{seq}-person(\d+)-interpolated\.3dmouthgt").values()}

    def __call__(self, cam: str) -> dict[str, GroundTruth]:
        """Persons with a file for this camera, plus persons with only a 3D file (seen by every camera)."""
        c = self.cams[cam]
        anywhere = {p for _, p in self.per_camera}
        persons = {p for cc, p in self.per_camera if cc == c} | (self.with_3d - anywhere)
        return {f"person{p}": self._person(c, p, self.timecodes[cam]) for p in sorted(persons)}

    def _person(self, c: int, p: int, timecodes: np.ndarray) -> GroundTruth:
        n = len(timecodes)
        files, find = self.files, self.index.find
        mouth3d = self._mouth3d(find(files.mouth3d(p)), timecodes)
        path = find(files.mouth2d(c, p))
        uv, in_view = read_mouth2d(path, n) if path else (np.full((n, 2), np.nan), np.zeros(n, dtype=bool))
        path = find(files.boxes(c, p)) or (find(files.boxes(c, None)) if p == 1 else None)
        boxes = read_boxes(path, n) if path else np.full((n, 4), np.nan)
        path = find(files.flags(c, p))
        visible, speaking = read_flags(path, n) if path else (in_view & np.isfinite(uv).all(-1), np.full(n, np.nan))
        return GroundTruth(mouth3d, uv, boxes, visible, speaking)

    def _mouth3d(self, path: Path | None, timecodes: np.ndarray) -> np.ndarray:
        """3D rows joined to frames by timecode: the row whose time is nearest the frame's 25 Hz slot."""
        out = np.full((len(timecodes), 3), np.nan)
        if path is None:
            return out
        t, xyz = read_mouth3d(path)
        keep = np.isfinite(xyz).all(-1)
        if self.drop:
            keep &= self.rig.in_room(torch.as_tensor(xyz, dtype=torch.float64)).numpy()
        slots, first = np.unique(np.rint(t[keep] * self.fps).astype(np.int64), return_index=True)
        if len(slots) == 0:
            return out
        pos = np.searchsorted(slots, timecodes).clip(max=len(slots) - 1)
        hit = slots[pos] == timecodes
        out[hit] = xyz[keep][first[pos[hit]]]
        return out


# --- writer --------------------------------------------------------------------------------------------------

def write_av163_sequence(
    folder: str | Path,
    name: str,
    rig_name_or_folder: str | Path,
    frames: Mapping[str, Iterable[np.ndarray]],
    frame_times: Mapping[str, np.ndarray],
    audio: np.ndarray,
    fs: int,
    truth: Mapping[str, Mapping[str, GroundTruth]],
    video: str = "jpg",
    *,
    audio_start: float = AUDIO_START_S,
    jpeg_quality: int = 95,
    overwrite: bool = False,
    extra_files: Mapping[str, str] | None = None,
) -> Path:
    """Write a sequence in the AV16.3 layout to `folder/name/` and return that path.

    frames: per camera ("cam<c>", cameras of the rig), RGB uint8 (H, W, 3) images, consumed once (a
    generator is fine). frame_times: (F,) seconds on the audio clock, whole 1/25 s frames, increasing.
    audio: (M, N) float in [-1, 1], M = the rig's microphones, at `fs` Hz. truth: per camera, per person
    ("person<p>"), F rows each. video: "jpg" (frame folders) or "avi" (Motion-JPEG). extra_files: more
    text files to store in the folder, {file name: content} (e.g. a simulator's scene description).

    The files are the module docstring's. Everything is written to a temporary folder that replaces
    `folder/name` only when complete; nothing is left behind on failure.
    """
    rig = avgeom.load_rig(rig_name_or_folder)
    fps = _integer_fps(rig.fps)
    if video not in ("jpg", "avi"):
        raise ValueError(f"video: expected 'jpg' or 'avi', got {video!r}")
    cams = _checked_cameras(rig, frames, frame_times, truth)
    timecodes = {cam: _timecodes(frame_times[cam], audio_start, fps, cam) for cam in cams}
    audio = _checked_audio(audio, len(rig.mics), fs)
    for cam, persons in truth.items():
        for person, gt in persons.items():
            _numbered(person, "person", f"truth[{cam!r}]")
            if len(gt.mouth3d) != len(timecodes[cam]):
                raise ValueError(f"truth[{cam!r}][{person!r}]: {len(gt.mouth3d)} rows, expected one per frame "
                                 f"({len(timecodes[cam])})")
    mouth3d = _merged_mouth3d(truth, timecodes)
    files = Av163Files(name)
    with atomic_folder(Path(folder) / name, overwrite) as out:
        for ch in range(audio.shape[0]):
            write_pcm16(out / files.wav(ch), audio[ch], fs)
        for cam, c in cams.items():
            write_timings(out / files.timings(c), timecodes[cam], fps)
            _write_video(out, files, c, rig.cameras[cam], frames[cam], len(timecodes[cam]), video, fps, jpeg_quality)
            for person, gt in truth.get(cam, {}).items():
                p = _numbered(person, "person", "truth")
                in_view = _in_image(gt.mouth2d, rig.cameras[cam])
                write_mouth2d(out / files.mouth2d(c, p), gt.mouth2d, in_view, timecodes[cam] / fps)
                write_boxes(out / files.boxes(c, p), gt.face_box)
                write_flags(out / files.flags(c, p), gt.visible, gt.speaking)
        for p, (slots, xyz) in mouth3d.items():
            write_mouth3d(out / files.mouth3d(p), slots, xyz, fps)
        (out / files.info()).write_text(json.dumps(
            {"layout": "AV16.3", "written_by": "stnet", "rig": _stored_rig(rig_name_or_folder, out),
             "audio_start_timecode_s": audio_start}, indent=2, sort_keys=True) + "\n")
        for file_name, text in (extra_files or {}).items():
            if Path(file_name).name != file_name:
                raise ValueError(f"extra_files: {file_name!r} must be a plain file name")
            (out / file_name).write_text(text)
    return Path(folder) / name


def _checked_cameras(rig: Rig, frames: Mapping, frame_times: Mapping, truth: Mapping) -> dict[str, int]:
    if set(frames) != set(frame_times):
        raise ValueError(f"frames, frame_times: expected the same cameras, got {sorted(frames)} and "
                         f"{sorted(frame_times)}")
    if not frames:
        raise ValueError("frames: expected at least one camera")
    for cam in [*frames, *truth]:
        if cam not in frames or cam not in rig.cameras:
            raise ValueError(f"camera {cam!r}: expected one of the written cameras {sorted(frames)}, all "
                             f"of the rig ({', '.join(rig.cameras)})")
    return {cam: _numbered(cam, "cam", "camera") for cam in sorted(frames, key=natural_key)}


def _timecodes(times: np.ndarray, audio_start: float, fps: int, cam: str) -> np.ndarray:
    """Frame times on the audio clock -> timecode frame counts, which must represent them exactly."""
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1 or len(t) == 0 or not np.isfinite(t).all():
        raise ValueError(f"frame_times[{cam!r}]: expected a non-empty 1-D array of finite seconds, got {t.shape}")
    n = np.rint(t * fps).astype(np.int64) + _whole_frames(audio_start, fps, "audio_start")
    worst = np.abs(t * fps - np.rint(t * fps)).max()
    if worst > 1e-6 * fps:
        raise ValueError(f"frame_times[{cam!r}]: timecodes store whole 1/{fps} s frames; a time is "
                         f"{worst / fps * 1e3:.3f} ms off the frame grid")
    if (np.diff(n) <= 0).any() or n[0] < 0:
        raise ValueError(f"frame_times[{cam!r}]: expected increasing times from -{audio_start} s on (one "
                         "frame per 1/fps at most)")
    return n


def _checked_audio(audio: np.ndarray, channels: int, fs: int) -> np.ndarray:
    a = np.asarray(audio)
    if a.ndim != 2 or a.shape[0] != channels:
        raise ValueError(f"audio: expected shape ({channels}, samples) for the rig's {channels} microphones, "
                         f"got {a.shape}")
    if channels % MICS_PER_ARRAY:
        raise ValueError(f"audio: the AV16.3 layout names microphones in arrays of {MICS_PER_ARRAY}, "
                         f"the rig has {channels}")
    if not (isinstance(fs, (int, np.integer)) and fs > 0):
        raise ValueError(f"fs: expected a positive integer sample rate in Hz, got {fs!r}")
    return a


def _merged_mouth3d(truth: Mapping[str, Mapping[str, GroundTruth]],
                    timecodes: dict[str, np.ndarray]) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Per person number: the timecode slots (R,) and world mouths (R, 3) of all cameras' known rows."""
    rows: dict[int, dict[int, tuple[str, tuple[float, ...]]]] = {}
    for cam, persons in truth.items():
        for person, gt in persons.items():
            p = _numbered(person, "person", "truth")
            known = np.isfinite(gt.mouth3d)
            partial = known.any(-1) & ~known.all(-1)
            if partial.any():
                raise ValueError(f"truth[{cam!r}][{person!r}].mouth3d: row {int(np.argmax(partial))} is partly NaN")
            slots = rows.setdefault(p, {})
            for n, xyz in zip(timecodes[cam][known.all(-1)].tolist(), gt.mouth3d[known.all(-1)].tolist()):
                other = slots.setdefault(n, (cam, tuple(xyz)))
                if other[1] != tuple(xyz):
                    raise ValueError(f"truth[{cam!r}][{person!r}].mouth3d: {xyz} differs from {other[0]}'s "
                                     f"{list(other[1])} at the same instant")
    return {p: (np.array(sorted(s), dtype=np.int64), np.array([s[n][1] for n in sorted(s)]).reshape(-1, 3))
            for p, s in sorted(rows.items())}


def _in_image(uv: np.ndarray, camera: avgeom.Camera) -> np.ndarray:
    """In-view flag of 0-based pixels: inside the image's pixel edges (the corpus's column 3)."""
    u, v = uv[:, 0], uv[:, 1]
    with np.errstate(invalid="ignore"):
        return (u >= -0.5) & (u <= camera.width - 0.5) & (v >= -0.5) & (v <= camera.height - 0.5)


def _write_video(out: Path, files: Av163Files, c: int, camera: avgeom.Camera, frames: Iterable[np.ndarray],
                 expected: int, video: str, fps: int, quality: int) -> None:
    size, where = (camera.width, camera.height), f"frames['cam{c}']"
    if video == "jpg":
        count = write_image_folder(out / files.jpg_folder(c) / "img", frames, size, where, quality)
    else:
        count = write_video_file(out / files.avi(c), frames, fps, size, where, quality)
    if count != expected:
        raise ValueError(f"{where}: {count} frames, but frame_times['cam{c}'] has {expected}")


def _stored_rig(rig_name_or_folder: str | Path, out: Path) -> str:
    """The json's rig entry: a built-in name, or "calib" after copying the calibration folder's files."""
    key = str(rig_name_or_folder)
    if key.lower() in calib.BUILT_IN or key.lower() == "av163":
        return "av16.3"
    (out / "calib").mkdir()
    for path in sorted(Path(rig_name_or_folder).iterdir()):
        if path.is_file():
            shutil.copyfile(path, out / "calib" / path.name)
    return "calib"
