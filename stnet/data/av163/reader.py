"""Read a sequence in the AV16.3 layout (a user's copy of the corpus, or a folder this project wrote)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import torch

import avgeom
from avgeom import Rig

from ...atomic import plain_name
from ..files import DataFormatError, FileIndex, MissingFilesError, natural_key
from ..media import FrameSource, ImageFolderFrames, VideoFileFrames, WavAudio
from ..sequence import GroundTruth, StoredSequence
from .lines import (
    AUDIO_START_S,
    integer_fps,
    read_boxes,
    read_flags,
    read_mouth2d,
    read_mouth3d,
    read_timings,
    whole_frames,
)
from .names import Av163Files, numbered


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
    treat 3D mouth rows outside `rig.source_box` as unknown (the corpus has garbage rows, e.g. seq25); default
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
        rig = avgeom.load_rig(_rig_location(rig, info, info_path, folder))
    fps = integer_fps(rig.fps)
    if audio_start is None:
        start = _stored_audio_start(info, info_path)
        try:
            start_frames = whole_frames(start, fps, "audio_start_timecode_s")
        except ValueError as exc:
            raise DataFormatError(info_path or folder, str(exc)) from None
    else:
        start = float(audio_start)
        start_frames = whole_frames(start, fps, "audio_start")
    drop = info_path is None if drop_outside_room is None else drop_outside_room

    numbers = sorted(int(m.group(1)) for m in index.matching(rf"{re.escape(name)}_timings_cam(\d+)").values())
    cams = {f"cam{c}": c for c in numbers}
    missing = [] if cams else [files.timings(numbered(cam, "cam", "rig camera")) for cam in rig.cameras]
    wavs = [index.find(files.wav(ch)) for ch in range(len(rig.mics))]
    found = index.matching(rf"{re.escape(name)}_array\d+_mic\d+\.wav")
    if len(found) > len(rig.mics):
        raise DataFormatError(folder, f"{len(found)} microphone wav files ({name}_array<a>_mic<k>.wav), but the rig "
                              f"{rig.name or ''} has {len(rig.mics)} microphones: pass the rig they were recorded with")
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

    audio = WavAudio(wavs, fs=rig.fs)
    for path, channels in zip(wavs, audio.channels):
        if channels != 1:
            raise DataFormatError(path, f"{channels} channels, expected a mono file (one file per microphone)")
    timecodes = {cam: read_timings(index.find(files.timings(c)), fps) for cam, c in cams.items()}
    for cam, c in cams.items():
        videos[cam] = _by_number(videos[cam], len(timecodes[cam]))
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


MAX_AUDIO_START_S = 360000.0
"""The latest audio start the sidecar may give, seconds on the timecode clock (100 hours)."""


def _rig_location(rig: str | Path | None, info: dict, info_path: Path | None, folder: Path) -> str | Path:
    """`rig` when given, else the sidecar's: a built-in rig name, or a calibration folder beside the
    sidecar inside the sequence folder (nothing outside it: the name is one plain path component)."""
    if rig is not None:
        return rig
    if info_path is None:
        return "av16.3"
    stored = info.get("rig", "av16.3")
    if isinstance(stored, str) and avgeom.rig_name(stored):
        return stored
    expected = f"a built-in rig ({', '.join(avgeom.BUILT_IN_RIGS)}) or a calibration folder inside {folder}"
    try:
        location = info_path.parent / plain_name(stored, "rig")
    except ValueError as exc:
        raise DataFormatError(info_path, f"{exc}: {expected}") from None
    if not location.is_dir() or not location.resolve().is_relative_to(folder.resolve()):
        raise DataFormatError(info_path, f"rig: {stored!r} is neither {expected}")
    return location


def _stored_audio_start(info: dict, info_path: Path | None) -> float:
    """The sidecar's audio start (seconds on the timecode clock), checked; `AUDIO_START_S` without one."""
    value = info.get("audio_start_timecode_s", AUDIO_START_S)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= MAX_AUDIO_START_S:
        raise DataFormatError(info_path or "", f"audio_start_timecode_s: expected seconds in [0, "
                              f"{MAX_AUDIO_START_S:g}], got {value!r}")
    return float(value)


def _by_number(source: FrameSource, count: int) -> FrameSource:
    """An image folder whose files are all named by number, addressed by those numbers (1-based, the
    writer's and ffmpeg's): a gap is a missing frame, not a shift. Other sources as they are."""
    if isinstance(source, ImageFolderFrames) and all(p is not None and p.stem.isdigit() for p in source.files):
        return ImageFolderFrames.numbered(source.path, [p for p in source.files if p is not None], count, first=1)
    return source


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
    """Parses one camera's ground truth files on demand (see the `stnet.data.av163` docstring)."""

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
            keep &= self.rig.in_source_box(torch.as_tensor(xyz, dtype=torch.float64)).numpy()
        slots, first = np.unique(np.rint(t[keep] * self.fps).astype(np.int64), return_index=True)
        if len(slots) == 0:
            return out
        pos = np.searchsorted(slots, timecodes).clip(max=len(slots) - 1)
        hit = slots[pos] == timecodes
        out[hit] = xyz[keep][first[pos[hit]]]
        return out
