"""CAV3D calibration files: the camera struct `camData` (C5SOT.mat / C5MOT.mat) and the array file.

`camData` fields read by name: `R` (3x3), `T` (3,), `K` (3x3), `kc` (5,, OpenCV order k1 k2 p1 p2 k3),
`ImgSize` ([rows, cols], MATLAB's size order), and, when present, `map` (uint8 undistortion validity
mask). The model is OpenCV's: X_cam = R X + T, with R a rotation: orthonormal to `ROTATION_TOL` and
det R = +1 (a reflection or a scaled matrix is a damaged file). No numbers are hard-coded: CAV3D's
calibration ships only with the corpus.

The microphone file (`MA0_pos.mat`) stores one column per microphone (3xM), the corpus layout; an Mx3
matrix (M != 3) is read as one row per microphone. A 3x3 matrix is always read in the corpus layout.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.io

from .av163 import _loadmat
from .errors import CalibrationFormatError, check_matrix, mat_field

ROTATION_TOL = 1e-6
"""Largest |R R^T - I| entry and |det R - 1| accepted for a camera rotation (the corpus stores doubles)."""


@dataclass(frozen=True)
class Cav3dCamera:
    R: np.ndarray  # (3, 3) world -> camera rotation
    T: np.ndarray  # (3,) world -> camera translation, metres
    K: np.ndarray  # (3, 3)
    kc: np.ndarray  # (5,) OpenCV order
    image_size: tuple[int, int]  # (height, width) pixels
    valid_map: np.ndarray | None = None  # uint8 mask, 255 where undistortion is valid


def read_cav3d_camera(path: str | Path) -> Cav3dCamera:
    path = Path(path)
    cd = mat_field(path, _loadmat(path), "camData")
    R = np.asarray(mat_field(path, cd, "R", "camData.R"), dtype=float)
    T = np.asarray(mat_field(path, cd, "T", "camData.T"), dtype=float).reshape(-1)
    K = np.asarray(mat_field(path, cd, "K", "camData.K"), dtype=float)
    kc = np.asarray(mat_field(path, cd, "kc", "camData.kc"), dtype=float).reshape(-1)
    size = np.asarray(mat_field(path, cd, "ImgSize", "camData.ImgSize"), dtype=float).reshape(-1)
    check_matrix(path, "camData.R", R, (3, 3), invertible=True)
    orthonormal = float(np.abs(R @ R.T - np.eye(3)).max())
    det = float(np.linalg.det(R))
    if orthonormal > ROTATION_TOL or abs(det - 1) > ROTATION_TOL:
        raise CalibrationFormatError(
            path, f"camData.R: expected a rotation (orthonormal, det +1, to {ROTATION_TOL:g}); "
            f"got max |R R^T - I| = {orthonormal:.3g}, det R = {det:.6g}")
    check_matrix(path, "camData.T", T, (3,))
    check_matrix(path, "camData.K", K, (3, 3), invertible=True)
    if kc.size not in (4, 5) or not np.isfinite(kc).all():
        raise CalibrationFormatError(path, f"camData.kc: expected 4 or 5 finite values, got {kc.size}")
    if size.size < 2 or not np.isfinite(size[:2]).all() or (size[:2] <= 0).any() \
            or (size[:2] != np.round(size[:2])).any() or (size[:2] > 1 << 16).any():
        raise CalibrationFormatError(path, f"camData.ImgSize: expected [rows, cols] whole numbers in 1 ... 65536, "
                                           f"got {size.tolist()}")
    valid_map = getattr(cd, "map", None)
    return Cav3dCamera(R, T, K, kc, (int(size[0]), int(size[1])),
                       None if valid_map is None else np.asarray(valid_map, dtype=np.uint8))


def write_cav3d_camera(path: str | Path, cam: Cav3dCamera) -> None:
    fields = {
        "R": cam.R, "T": cam.T.reshape(3, 1), "K": cam.K, "kc": cam.kc.reshape(-1, 1),
        "RT": np.hstack([cam.R, cam.T.reshape(3, 1)]), "ImgSize": np.array(cam.image_size, dtype=float),
        "dataset": "CAV3D",
    }
    if cam.valid_map is not None:
        fields["map"] = cam.valid_map
    scipy.io.savemat(str(path), {"camData": fields})


def read_cav3d_mics(path: str | Path, variable: str | None = None) -> np.ndarray:
    """Microphone positions (M, 3) metres from a .mat file (e.g. `MA0_pos.mat`).

    Reads `variable` if given, else the file's only numeric matrix with a side of 3 (3xM or Mx3).
    """
    path = Path(path)
    data = _loadmat(path)
    if variable is None:
        candidates = [k for k, v in data.items() if not k.startswith("__") and isinstance(v, np.ndarray)
                      and v.dtype.kind in "fiu" and v.ndim == 2 and 3 in v.shape]
        if len(candidates) != 1:
            raise CalibrationFormatError(
                path, f"expected one 3xM or Mx3 matrix of mic positions, found {candidates or 'none'}; "
                "name it with variable=")
        variable = candidates[0]
    pos = np.asarray(mat_field(path, data, variable), dtype=float)
    if pos.ndim != 2 or 3 not in pos.shape:
        raise CalibrationFormatError(path, f"{variable}: expected a 3xM or Mx3 matrix, got shape {pos.shape}")
    pos = pos.T if pos.shape[0] == 3 else pos  # the corpus layout, 3xM (3x3 included); else Mx3
    check_matrix(path, variable, pos, pos.shape)
    return pos.copy()


def write_cav3d_mics(path: str | Path, positions: np.ndarray, variable: str = "MA0_pos") -> None:
    scipy.io.savemat(str(path), {variable: np.asarray(positions, dtype=float).T})
