"""Write a sequence in the AV16.3 layout (e.g. a simulated scene), atomically and byte-reproducibly."""

from __future__ import annotations

import shutil
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

import avgeom
from avgeom import Rig

from ...atomic import atomic_path
from ...strict_json import to_json
from ..files import natural_key
from ..media import write_image_folder, write_pcm16, write_video_file
from ..sequence import GroundTruth
from .lines import (
    AUDIO_START_S,
    integer_fps,
    whole_frames,
    write_boxes,
    write_flags,
    write_mouth2d,
    write_mouth3d,
    write_timings,
)
from .names import MICS_PER_ARRAY, Av163Files, numbered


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

    The files are the `stnet.data.av163` docstring's. Everything is written to a temporary folder that
    replaces `folder/name` only when complete; nothing is left behind on failure.
    """
    rig = avgeom.load_rig(rig_name_or_folder)
    fps = integer_fps(rig.fps)
    if video not in ("jpg", "avi"):
        raise ValueError(f"video: expected 'jpg' or 'avi', got {video!r}")
    cams = _checked_cameras(rig, frames, frame_times, truth)
    timecodes = {cam: _timecodes(frame_times[cam], audio_start, fps, cam) for cam in cams}
    audio = _checked_audio(audio, len(rig.mics), fs)
    for cam, persons in truth.items():
        for person, gt in persons.items():
            numbered(person, "person", f"truth[{cam!r}]")
            if len(gt.mouth3d) != len(timecodes[cam]):
                raise ValueError(f"truth[{cam!r}][{person!r}]: {len(gt.mouth3d)} rows, expected one per frame "
                                 f"({len(timecodes[cam])})")
    mouth3d = _merged_mouth3d(truth, timecodes)
    files = Av163Files(name)
    with atomic_path(Path(folder) / name, folder=True, overwrite=overwrite) as out:
        for ch in range(audio.shape[0]):
            write_pcm16(out / files.wav(ch), audio[ch], fs)
        for cam, c in cams.items():
            write_timings(out / files.timings(c), timecodes[cam], fps)
            _write_video(out, files, c, rig.cameras[cam], frames[cam], len(timecodes[cam]), video, fps, jpeg_quality)
            for person, gt in truth.get(cam, {}).items():
                p = numbered(person, "person", "truth")
                in_view = _in_image(gt.mouth2d, rig.cameras[cam])
                write_mouth2d(out / files.mouth2d(c, p), gt.mouth2d, in_view, timecodes[cam] / fps)
                write_boxes(out / files.boxes(c, p), gt.face_box)
                write_flags(out / files.flags(c, p), gt.visible, gt.speaking)
        for p, (slots, xyz) in mouth3d.items():
            write_mouth3d(out / files.mouth3d(p), slots, xyz, fps)
        (out / files.info()).write_text(to_json(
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
    return {cam: numbered(cam, "cam", "camera") for cam in sorted(frames, key=natural_key)}


def _timecodes(times: np.ndarray, audio_start: float, fps: int, cam: str) -> np.ndarray:
    """Frame times on the audio clock -> timecode frame counts, which must represent them exactly."""
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1 or len(t) == 0 or not np.isfinite(t).all():
        raise ValueError(f"frame_times[{cam!r}]: expected a non-empty 1-D array of finite seconds, got {t.shape}")
    n = np.rint(t * fps).astype(np.int64) + whole_frames(audio_start, fps, "audio_start")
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
            p = numbered(person, "person", "truth")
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
    if avgeom.rig_name(key):
        return avgeom.rig_name(key)
    (out / "calib").mkdir()
    for path in sorted(Path(rig_name_or_folder).iterdir()):
        if path.is_file():
            shutil.copyfile(path, out / "calib" / path.name)
    return "calib"
