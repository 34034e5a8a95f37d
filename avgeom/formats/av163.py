"""AV16.3 calibration files: readers and writers.

| file | content |
|---|---|
| `cam<c>.rad` | K11 ... K33 (9 lines), a separator, kc1 ... kc4, a separator, `alpha_c = v` |
| `camera<c>.Pmat.cal` | the 3x4 projection matrix as ASCII rows (MATLAB `save -ASCII`) |
| `rigid010203.mat` | struct `rigid`, field `Pmat`: the 4x4 calibration-frame -> world alignment |
| `cam.mat` | struct array `cam` (1x3), fields `Pmat`, `K`, `alpha_c`, `kc` (read by name) |
| `gt.mat` | struct `gt`, field `mic_pos` (3x16 measured microphone positions, read by name) |

All figures are in the corpus's conventions (1-based pixels); `avgeom.Camera.from_pmat` converts.
Every reader raises `CalibrationFormatError` naming the file and what is wrong.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io

from .errors import CalibrationFormatError, check_matrix, mat_field, read_text
from .matfile import load_mat


@dataclass(frozen=True)
class Av163Camera:
    """One AV16.3 camera as the corpus stores it (1-based pixels)."""

    pmat: np.ndarray  # (3, 4) projection matrix of the calibration frame
    K: np.ndarray  # (3, 3) intrinsics
    kc: np.ndarray  # (4,) or (5,) Bouguet distortion (k1, k2, p1, p2[, k5])
    alpha_c: float  # skew coefficient


_RAD_K = [f"K{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def read_rad(path: str | Path) -> tuple[np.ndarray, np.ndarray, float]:
    """`cam<c>.rad` -> (K (3, 3), kc (4,), alpha_c). A missing `alpha_c` line means 0."""
    path = Path(path)
    values: dict[str, float] = {}
    for lineno, line in enumerate(read_text(path).splitlines(), start=1):
        m = re.match(r"\s*(K\d\d|kc\d|alpha_c)\s*=\s*(.*?)\s*;?\s*$", line)
        if not m:
            continue
        name, text = m.groups()
        if not re.fullmatch(_NUMBER, text):
            raise CalibrationFormatError(path, f"line {lineno}: {name} = {text!r} is not a number")
        if name in values:
            raise CalibrationFormatError(path, f"line {lineno}: {name} appears twice")
        values[name] = float(text)
    missing = [k for k in [*_RAD_K, "kc1", "kc2", "kc3", "kc4"] if k not in values]
    if missing:
        raise CalibrationFormatError(path, f"missing entries {', '.join(missing)}")
    K = np.array([values[k] for k in _RAD_K]).reshape(3, 3)
    check_matrix(path, "K", K, (3, 3), invertible=True)
    kc = np.array([values[f"kc{i}"] for i in range(1, 5)])
    alpha = values.get("alpha_c", 0.0)
    check_matrix(path, "kc", kc, (4,))
    check_matrix(path, "alpha_c", np.array(alpha), ())
    return K, kc, alpha


def write_rad(path: str | Path, K: np.ndarray, kc: np.ndarray, alpha_c: float = 0.0) -> None:
    """Write a `.rad` file in the corpus layout (values at full double precision)."""
    K = np.asarray(K, dtype=float).reshape(3, 3)
    kc = np.asarray(kc, dtype=float).reshape(-1)
    if kc.size == 5 and kc[4] != 0:
        raise ValueError("kc: the .rad format stores only kc1..kc4; k5 must be 0")
    lines = [f"{name} = {v!r}" for name, v in zip(_RAD_K, K.reshape(-1).tolist())]
    lines.append("")
    lines += [f"kc{i + 1} = {v!r}" for i, v in enumerate(kc[:4].tolist())]
    lines.append("")
    lines.append(f"alpha_c = {float(alpha_c)!r}")
    Path(path).write_text("\n".join(lines) + "\n")


def read_pmat(path: str | Path) -> np.ndarray:
    """`camera<c>.Pmat.cal` -> (3, 4) projection matrix, with an invertible left 3x3 block."""
    path = Path(path)
    rows = [line.split() for line in read_text(path).splitlines() if line.strip()]
    try:
        values = [[float(v) for v in row] for row in rows]
    except ValueError as exc:
        raise CalibrationFormatError(path, f"not a table of numbers ({exc})") from None
    if len(values) != 3 or any(len(r) != 4 for r in values):
        shape = f"{len(values)} rows of {sorted({len(r) for r in values})} values"
        raise CalibrationFormatError(path, f"expected a 3x4 matrix (3 rows of 4 numbers), got {shape}")
    P = np.array(values)
    check_matrix(path, "Pmat", P, (3, 4))
    check_matrix(path, "Pmat[:, :3]", P[:, :3], (3, 3), invertible=True)
    return P


def write_pmat(path: str | Path, pmat: np.ndarray) -> None:
    """Write a 3x4 matrix as ASCII rows."""
    P = np.asarray(pmat, dtype=float).reshape(3, 4)
    Path(path).write_text("".join("  ".join(repr(v) for v in row) + "\n" for row in P.tolist()))


def read_rigid(path: str | Path) -> np.ndarray:
    """`rigid010203.mat` -> the (4, 4) alignment `rigid.Pmat`."""
    path = Path(path)
    rigid = mat_field(path, _loadmat(path), "rigid")
    A = np.asarray(mat_field(path, rigid, "Pmat", "rigid.Pmat"), dtype=float)
    check_matrix(path, "rigid.Pmat", A, (4, 4), invertible=True)
    return A


def write_rigid(path: str | Path, align: np.ndarray) -> None:
    scipy.io.savemat(str(path), {"rigid": {"Pmat": np.asarray(align, dtype=float)}})


def read_cam_mat(path: str | Path) -> list[Av163Camera]:
    """`cam.mat` -> one `Av163Camera` per entry of the struct array `cam`, fields read by name."""
    path = Path(path)
    cams = np.atleast_1d(mat_field(path, _loadmat(path), "cam")).reshape(-1)
    out = []
    for i, c in enumerate(cams):
        where = f"cam({i + 1})"
        P = np.asarray(mat_field(path, c, "Pmat", f"{where}.Pmat"), dtype=float)
        K = np.asarray(mat_field(path, c, "K", f"{where}.K"), dtype=float)
        kc = np.asarray(mat_field(path, c, "kc", f"{where}.kc"), dtype=float).reshape(-1)
        alpha = np.asarray(mat_field(path, c, "alpha_c", f"{where}.alpha_c"), dtype=float).reshape(-1)
        check_matrix(path, f"{where}.Pmat", P, (3, 4))
        check_matrix(path, f"{where}.K", K, (3, 3), invertible=True)
        if kc.size not in (4, 5):
            raise CalibrationFormatError(path, f"{where}.kc: expected 4 or 5 values, got {kc.size}")
        if alpha.size != 1:
            raise CalibrationFormatError(path, f"{where}.alpha_c: expected one number, got {alpha.size}")
        check_matrix(path, f"{where}.kc", kc, kc.shape)
        check_matrix(path, f"{where}.alpha_c", alpha, (1,))
        out.append(Av163Camera(P, K, kc, float(alpha[0])))
    return out


def write_cam_mat(path: str | Path, cameras: list[Av163Camera]) -> None:
    rec = np.zeros((1, len(cameras)), dtype=[("Pmat", object), ("K", object), ("alpha_c", object), ("kc", object)])
    for i, c in enumerate(cameras):
        rec[0, i] = (c.pmat, c.K, np.array([[c.alpha_c]]), np.asarray(c.kc).reshape(-1, 1))
    scipy.io.savemat(str(path), {"cam": rec})


def read_mic_pos(path: str | Path) -> np.ndarray:
    """`gt.mat` -> microphone positions (M, 3) metres from the field `gt.mic_pos` (stored 3xM)."""
    path = Path(path)
    gt = mat_field(path, _loadmat(path), "gt")
    pos = np.asarray(mat_field(path, gt, "mic_pos", "gt.mic_pos"), dtype=float)
    if pos.ndim != 2 or pos.shape[0] != 3:
        raise CalibrationFormatError(path, f"gt.mic_pos: expected a 3xM matrix, got shape {pos.shape}")
    check_matrix(path, "gt.mic_pos", pos, pos.shape)
    return pos.T.copy()


def write_mic_pos(path: str | Path, positions: np.ndarray, **other_fields: Any) -> None:
    """Write `gt.mat` with `gt.mic_pos` (3xM) and any other fields given."""
    gt = {"mic_pos": np.asarray(positions, dtype=float).T, **other_fields}
    scipy.io.savemat(str(path), {"gt": gt})


def _loadmat(path: Path) -> Any:
    return load_mat(path)
