"""Track results: one speaker's estimates on one camera, and their CSV / JSON files.

CSV columns: frame, time, speaker, u, v, x, y, z, quality, state (one row per frame and speaker; pixels
0-based, world metres, empty cells where a value does not exist, e.g. no 3D for an image-only method).
Files are written atomically (`stnet.atomic`), so an interrupted run never leaves a partial file.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import atomic_path, write_text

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


def _cell(v: float) -> str:
    return "" if not math.isfinite(v) else f"{v:.6g}"


def write_csv(tracks: Iterable[Track], path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for tr in tracks:
            for i in range(len(tr.frames)):
                w.writerow([int(tr.frames[i]), f"{tr.times[i]:.4f}", tr.speaker, *map(_cell, tr.uv[i]),
                            *map(_cell, tr.xyz[i]), _cell(tr.quality[i]), tr.state[i]])
    return path


def read_csv(path: str | Path) -> list[Track]:
    path = Path(path)
    rows: dict[str, list[list[str]]] = {}
    with path.open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header != COLUMNS:
            raise ValueError(f"{path}: expected the columns {','.join(COLUMNS)}, got {header}")
        for lineno, row in enumerate(reader, start=2):
            if len(row) != len(COLUMNS):
                raise ValueError(f"{path}: line {lineno}: expected {len(COLUMNS)} fields, got {len(row)}")
            rows.setdefault(row[2], []).append(row)

    def num(col: list[str]) -> np.ndarray:
        return np.array([float(v) if v else np.nan for v in col])

    out = []
    for speaker, rs in rows.items():
        cols = list(zip(*rs))
        out.append(Track(speaker, num(cols[0]).astype(int), num(cols[1]), np.stack([num(cols[3]), num(cols[4])], -1),
                         np.stack([num(cols[5]), num(cols[6]), num(cols[7])], -1), num(cols[8]), list(cols[9])))
    return out


def write_json(tracks: Iterable[Track], path: str | Path, **meta: object) -> Path:
    """JSON: {"meta": ..., "tracks": [{speaker, frames, times, uv, xyz, quality, state}]}, NaN as null."""
    def clean(a: np.ndarray) -> list:
        return [None if isinstance(v, float) and not math.isfinite(v) else v for v in a.tolist()] if a.ndim == 1 \
            else [clean(r) for r in a]

    doc = {"meta": meta, "tracks": [
        {"speaker": t.speaker, "frames": t.frames.tolist(), "times": clean(t.times), "uv": clean(t.uv),
         "xyz": clean(t.xyz), "quality": clean(t.quality), "state": t.state} for t in tracks]}
    return write_text(path, json.dumps(doc, default=str) + "\n")
