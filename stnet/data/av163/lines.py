"""The line formats of the AV16.3 text files: timecodes and timings, 2D and 3D mouths, face boxes, flags.

Readers return 0-based pixels (1-based on disk, shifted in exact decimal arithmetic) and raise
`DataFormatError` naming the file, line and field; writers are their exact inverses.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..files import DataFormatError, format_float, format_shifted, number, read_rows

AUDIO_START_S = 10.0
"""Timecode (seconds) at which the audio starts (AV3T's `af1_timestamp`)."""
FLAGS_HEADER = "frame,visible,speaking"
_TIMECODE = re.compile(r"(\d+):(\d\d):(\d\d)\.(\d\d)")


def integer_fps(fps: float) -> int:
    if abs(fps - round(fps)) > 1e-9 or fps <= 0:
        raise ValueError(f"fps: timecodes count whole frames, so the frame rate must be an integer, got {fps}")
    return round(fps)


def whole_frames(seconds: float, fps: int, what: str) -> int:
    n = round(seconds * fps)
    if abs(n - seconds * fps) > 1e-6:
        raise ValueError(f"{what}: {seconds} s is not a whole number of 1/{fps} s video frames")
    return n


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
