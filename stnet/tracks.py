"""Track results: one speaker's estimates on one camera, and their CSV / JSON files.

CSV columns: frame, time, speaker, u, v, x, y, z, quality, state (one row per frame and speaker; pixels
0-based, world metres, seconds on the audio clock, empty cells where a value does not exist, e.g. no 3D for
an image-only method); `stnet.schema.write_tracks_schema` writes their description beside the CSV.
Files are written atomically (`stnet.atomic`), so an interrupted run never leaves a partial file.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from avgeom import __version__

from .atomic import atomic_path, write_text
from .data.files import DataFormatError, number
from .schema import TRACK_UNITS
from .strict_json import to_json

COLUMNS = ["frame", "time", "speaker", "u", "v", "x", "y", "z", "quality", "state"]


@dataclass
class Track:
    """Estimates of one speaker, one row per video frame: uv (F, 2) px, xyz (F, 3) m, quality (F,),
    state (F,) strings (what the tracker did: e.g. "track", "update", "reset", "no-face")."""

    speaker: str
    frames: np.ndarray
    times: np.ndarray
    uv: np.ndarray
    xyz: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))
    quality: np.ndarray = field(default_factory=lambda: np.empty(0))
    state: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        n = len(self.frames)
        self.frames = np.asarray(self.frames, dtype=int)
        self.times = np.asarray(self.times, dtype=float)
        self.uv = np.asarray(self.uv, dtype=float).reshape(n, 2)
        self.xyz = np.full((n, 3), np.nan) if len(self.xyz) == 0 else np.asarray(self.xyz, dtype=float)
        self.quality = np.full(n, np.nan) if len(self.quality) == 0 else np.asarray(self.quality, dtype=float)
        self.state = list(self.state) if self.state else ["track"] * n
        for name, shape in {"times": (n,), "xyz": (n, 3), "quality": (n,)}.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"Track.{name}: expected shape {shape}, got {getattr(self, name).shape}")
        if len(self.state) != n:
            raise ValueError(f"Track.state: expected {n} entries, got {len(self.state)}")


def csv_cell(v: float) -> str:
    """A number as a CSV cell: 6 significant digits, empty where it does not exist (NaN, inf)."""
    return "" if not math.isfinite(v) else f"{v:.6g}"


def write_csv(tracks: Iterable[Track], path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for tr in tracks:
            for i in range(len(tr.frames)):
                w.writerow([int(tr.frames[i]), f"{tr.times[i]:.4f}", tr.speaker, *map(csv_cell, tr.uv[i]),
                            *map(csv_cell, tr.xyz[i]), csv_cell(tr.quality[i]), tr.state[i]])
    return path


def read_csv(path: str | Path) -> list[Track]:
    """The tracks of a file `write_csv` wrote; a malformed file raises `DataFormatError` naming it and the line."""
    path = Path(path)
    rows: dict[str, list[list[float]]] = {}
    states: dict[str, list[str]] = {}
    try:
        with path.open(newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header != COLUMNS:
                raise DataFormatError(path, f"expected the columns {','.join(COLUMNS)}, got {header}", 1)
            for line, row in enumerate(reader, start=2):
                if len(row) != len(COLUMNS):
                    raise DataFormatError(path, f"expected {len(COLUMNS)} fields, got {len(row)}", line)
                values = [number(path, line, "frame", row[0], int), number(path, line, "time", row[1])]
                values += [number(path, line, name, text) if text else math.nan
                           for name, text in zip(COLUMNS[3:9], row[3:9])]
                rows.setdefault(row[2], []).append(values)
                states.setdefault(row[2], []).append(row[9])
    except (UnicodeDecodeError, csv.Error) as exc:
        raise DataFormatError(path, f"not a CSV text file ({exc})") from None
    out = []
    for speaker, values in rows.items():
        a = np.array(values, dtype=np.float64)
        out.append(Track(speaker, a[:, 0].astype(int), a[:, 1], a[:, 2:4], a[:, 4:7], a[:, 7], states[speaker]))
    return out


def write_json(tracks: Iterable[Track], path: str | Path, **meta: object) -> Path:
    """JSON: {"units": ..., "package_version": ..., "meta": ..., "tracks": [{speaker, frames, times, uv, xyz,
    quality, state}]}, NaN as null; "units" states each array's unit and frame (`stnet.schema.TRACK_UNITS`);
    "package_version" is the stnet-av version that wrote it."""
    doc = {"units": TRACK_UNITS, "package_version": __version__, "meta": meta, "tracks": [
        {"speaker": t.speaker, "frames": t.frames, "times": t.times, "uv": t.uv, "xyz": t.xyz,
         "quality": t.quality, "state": t.state} for t in tracks]}
    return write_text(path, to_json(doc) + "\n")
