"""Errors and checks shared by the calibration readers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


class CalibrationFormatError(ValueError):
    """A calibration file is missing, malformed or holds an unusable matrix."""

    def __init__(self, path: str | Path, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path = Path(path)
        self.problem = problem


def read_text(path: Path) -> str:
    if not path.is_file():
        raise CalibrationFormatError(path, "file not found")
    try:
        return path.read_text()
    except UnicodeDecodeError:
        raise CalibrationFormatError(path, "not a text file") from None


def check_matrix(
    path: Path, name: str, m: np.ndarray, shape: tuple[int, ...], invertible: bool = False
) -> None:
    """Raise unless `m` has `shape`, finite entries and, if asked, a well-conditioned inverse."""
    if m.shape != tuple(shape):
        raise CalibrationFormatError(path, f"{name}: expected shape {tuple(shape)}, got {m.shape}")
    if not np.isfinite(m).all():
        raise CalibrationFormatError(path, f"{name}: contains NaN or infinite values")
    if invertible and np.linalg.cond(m) > 1e12:
        raise CalibrationFormatError(path, f"{name}: the matrix is singular")


def mat_field(path: Path, obj: Any, name: str, where: str | None = None) -> Any:
    """`obj[name]` for a loadmat dict or `obj.name` for a MATLAB struct, with a clear error."""
    where = where or name
    try:
        return obj[name] if isinstance(obj, dict) else getattr(obj, name)
    except (KeyError, AttributeError):
        have = sorted(k for k in (obj if isinstance(obj, dict) else getattr(obj, "_fieldnames", []))
                      if not str(k).startswith("__"))
        raise CalibrationFormatError(path, f"missing {where} (found: {', '.join(have) or 'nothing'})") from None
