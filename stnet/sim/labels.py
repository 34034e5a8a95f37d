"""Per-frame condition labels of a simulated sequence: `<name>_conditions.csv` and `read_conditions`.

The file holds one row per (camera, frame, person, condition) that the condition affects:

    frame,camera,person,condition,modality,phase
    112,cam1,person1,dark,vision,on

- frame: the 0-based index of the frame in that camera's frames (`Sequence.frame(camera, frame)`).
- camera: "cam<c>"; audio conditions are written for every camera's frames, so one camera's rows
  always describe that camera's view of the scene.
- person: "person<p>", the person whose tracking the condition makes hard in that frame.
- condition: a name of `stnet.sim.conditions.CONDITIONS`; modality: "vision" or "audio".
- phase: "on" while the condition holds; "after" (vision conditions only) for the frames within
  `conditions.RECOVERY_S` seconds after an "on" run ends, when a tracker must find the person again
  (frames where a person is hidden or outside the image carry no ground-truth position to score).

Rows are sorted by (camera, frame, person, condition). A sequence without conditions has the header only.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stnet.data.files import DataFormatError

COLUMNS = ("frame", "camera", "person", "condition", "modality", "phase")
MODALITIES = ("vision", "audio")
PHASES = ("on", "after")
SUFFIX = "_conditions.csv"


@dataclass(frozen=True)
class ConditionLabels:
    """The rows of a conditions table as parallel arrays (N,): frame (int), camera, person, condition,
    modality and phase (str)."""

    frame: np.ndarray
    camera: np.ndarray
    person: np.ndarray
    condition: np.ndarray
    modality: np.ndarray
    phase: np.ndarray

    def __len__(self) -> int:
        return len(self.frame)

    @property
    def conditions(self) -> list[str]:
        """The condition names present, sorted."""
        return sorted(set(self.condition.tolist()))

    def mask(self, camera: str, condition: str, person: str, num_frames: int,
             phases: tuple[str, ...] = PHASES) -> np.ndarray:
        """(num_frames,) bool: the frames of `camera` where `condition` affects `person` in `phases`."""
        rows = (self.camera == camera) & (self.condition == condition) & (self.person == person) \
            & np.isin(self.phase, phases)
        out = np.zeros(num_frames, dtype=bool)
        frames = self.frame[rows]
        out[frames[frames < num_frames]] = True
        return out

    def any_mask(self, camera: str, person: str, num_frames: int, modality: str | None = None,
                 phases: tuple[str, ...] = PHASES) -> np.ndarray:
        """(num_frames,) bool: the frames of `camera` where any condition (of `modality`, if given)
        affects `person`."""
        out = np.zeros(num_frames, dtype=bool)
        for name in self.conditions:
            rows = self.condition == name
            if modality is None or modality in set(self.modality[rows].tolist()):
                out |= self.mask(camera, name, person, num_frames, phases)
        return out


def empty_labels() -> ConditionLabels:
    return ConditionLabels(np.zeros(0, np.int64), *(np.zeros(0, dtype="<U1") for _ in COLUMNS[1:]))


def labels_from_rows(rows: list[tuple[int, str, str, str, str, str]]) -> ConditionLabels:
    """A table from (frame, camera, person, condition, modality, phase) tuples, sorted, duplicates dropped."""
    if not rows:
        return empty_labels()
    unique = sorted(set(rows), key=lambda r: (_natural(r[1]), r[0], _natural(r[2]), r[3], r[5]))
    cols = list(zip(*unique))
    return ConditionLabels(np.asarray(cols[0], np.int64), *(np.asarray(c, dtype=str) for c in cols[1:]))


def format_conditions(labels: ConditionLabels) -> str:
    """The CSV text of `labels` (header first, "\\n" line ends)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for k in range(len(labels)):
        writer.writerow([int(labels.frame[k]), labels.camera[k], labels.person[k], labels.condition[k],
                         labels.modality[k], labels.phase[k]])
    return buf.getvalue()


def read_conditions(seq_dir: str | Path) -> ConditionLabels:
    """The condition labels of the simulated sequence in `seq_dir` (its `<name>_conditions.csv`).

    A folder without such a file (a real recording, or a sequence simulated before conditions existed)
    has no labels: an empty table. A malformed file raises `DataFormatError` naming the file and line."""
    folder = Path(seq_dir)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: not a sequence folder")
    found = sorted(folder.glob(f"*{SUFFIX}"))
    if not found:
        return empty_labels()
    if len(found) > 1:
        raise DataFormatError(folder, f"expected one *{SUFFIX} file, found {', '.join(p.name for p in found)}")
    return parse_conditions(found[0].read_text(), found[0])


def parse_conditions(text: str, path: str | Path = "<conditions>") -> ConditionLabels:
    """Parse the CSV `text` of a conditions table; errors name `path` and the line."""
    lines = text.splitlines()
    if not lines or tuple(lines[0].split(",")) != COLUMNS:
        raise DataFormatError(path, f"expected the header {','.join(COLUMNS)}", 1)
    rows = []
    for number, fields in enumerate(csv.reader(lines[1:]), start=2):
        if len(fields) != len(COLUMNS):
            raise DataFormatError(path, f"expected {len(COLUMNS)} fields, got {len(fields)}", number)
        frame, camera, person, condition, modality, phase = fields
        if not frame.isdigit():
            raise DataFormatError(path, f"frame: expected a frame index >= 0, got {frame!r}", number)
        if modality not in MODALITIES:
            raise DataFormatError(path, f"modality: expected one of {', '.join(MODALITIES)}, got {modality!r}", number)
        if phase not in PHASES:
            raise DataFormatError(path, f"phase: expected one of {', '.join(PHASES)}, got {phase!r}", number)
        if not (camera and person and condition):
            raise DataFormatError(path, "camera, person, condition: expected non-empty names", number)
        rows.append((int(frame), camera, person, condition, modality, phase))
    return labels_from_rows(rows)


def _natural(name: str) -> tuple:
    digits = "".join(ch for ch in name if ch.isdigit())
    return (name.rstrip("0123456789"), int(digits) if digits else -1, name)
