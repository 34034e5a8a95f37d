"""A rig: the calibrated cameras, the microphones and the room of one recording set-up.

`load_rig("av16.3")` gives the built-in AV16.3 rig; `load_rig(folder)` reads a user's calibration folder
in the AV16.3 layout (`camera<c>.Pmat.cal` + `cam<c>.rad`, or `cam.mat`; `rigid010203.mat`; optional
`gt.mat` with measured mic positions) or the CAV3D layout (`C5SOT.mat` / `C5MOT.mat`, `MA0_pos.mat`).
An optional `rig.json` in the folder gives image size, rates and the room box (see calib/av163).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

import calib

from .camera import Camera
from .formats import av163, cav3d
from .formats.errors import CalibrationFormatError
from .maps import room_mask
from .mics import MicArray


@dataclass
class Rig:
    """Cameras by name, microphones, and the room box (lo (3,), hi (3,)) of valid source positions."""

    cameras: Mapping[str, Camera]
    mics: MicArray
    room: tuple[torch.Tensor, torch.Tensor]
    fs: int
    fps: float
    name: str = ""
    info: dict = field(default_factory=dict)

    def in_room(self, points: torch.Tensor) -> torch.Tensor:
        """True for points (..., 3) strictly inside the room box (the reference's mask)."""
        return room_mask(points, self.room)


def load_rig(name_or_path: str | Path) -> Rig:
    """The built-in rig `"av16.3"`, or the calibration folder at `name_or_path`."""
    key = str(name_or_path)
    if key.lower() in ("av16.3", "av163"):
        return _load_av163(calib.folder("av16.3"), name="av16.3")
    folder = Path(name_or_path)
    if not folder.is_dir():
        raise FileNotFoundError(
            f"load_rig: {folder} is neither a built-in rig ({', '.join(calib.BUILT_IN)}) nor a folder")
    if list(folder.glob("camera*.Pmat.cal")) or (folder / "cam.mat").is_file():
        return _load_av163(folder, name=folder.name)
    if list(folder.glob("C*SOT.mat")) or list(folder.glob("C*MOT.mat")):
        return _load_cav3d(folder)
    raise FileNotFoundError(
        f"load_rig: no calibration found in {folder}: expected AV16.3 files (camera<c>.Pmat.cal with "
        "cam<c>.rad, or cam.mat, and rigid010203.mat) or CAV3D files (C5SOT.mat / C5MOT.mat, MA0_pos.mat)")


_AV163_DEFAULTS = {"image_size": {"width": 360, "height": 288}, "video_fps": 25, "audio_fs": 16000,
                   "room_bounds_m": {"lo": [-1.8, -7.2, -0.04], "hi": [1.8, 2.0, 1.56]}}


def _load_av163(folder: Path, name: str) -> Rig:
    info = {**_AV163_DEFAULTS, **_rig_json(folder)}
    width, height = int(info["image_size"]["width"]), int(info["image_size"]["height"])
    align = av163.read_rigid(folder / "rigid010203.mat")
    if (folder / "cam.mat").is_file() and not list(folder.glob("camera*.Pmat.cal")):
        raw = {f"cam{i + 1}": c for i, c in enumerate(av163.read_cam_mat(folder / "cam.mat"))}
    else:
        raw = {}
        for pmat_file in sorted(folder.glob("camera*.Pmat.cal")):
            c = pmat_file.name.removeprefix("camera").removesuffix(".Pmat.cal")
            K, kc, alpha = av163.read_rad(folder / f"cam{c}.rad")
            raw[f"cam{c}"] = av163.Av163Camera(av163.read_pmat(pmat_file), K, kc, alpha)
    cameras = {n: Camera.from_pmat(c.pmat, c.K, c.kc, c.alpha_c, align, width, height, name=n)
               for n, c in raw.items()}
    gt = folder / "gt.mat"
    if not gt.is_file():
        gt = calib.folder("av16.3") / "gt.mat"
        info["microphones"] = "nominal AV16.3 geometry (no gt.mat in the folder)"
    mics = MicArray(av163.read_mic_pos(gt))
    return Rig(cameras, mics, _room(info, folder), int(info["audio_fs"]), float(info["video_fps"]), name, info)


_CAV3D_DEFAULTS = {"video_fps": 15, "audio_fs": 96000,
                   "room_bounds_m": {"lo": [0.0, 0.0, 0.0], "hi": [4.77, 5.95, 4.5]}}


def _load_cav3d(folder: Path) -> Rig:
    info = {**_CAV3D_DEFAULTS, **_rig_json(folder)}
    cameras = {}
    for f in sorted(list(folder.glob("C*SOT.mat")) + list(folder.glob("C*MOT.mat"))):
        c = cav3d.read_cav3d_camera(f)
        h, w = c.image_size
        cameras[f.stem] = Camera.from_opencv(c.K, c.kc, c.R, c.T, w, h, name=f.stem)
    mic_files = sorted(folder.glob("MA*_pos.mat"))
    if not mic_files:
        raise FileNotFoundError(f"load_rig: {folder} has CAV3D cameras but no MA*_pos.mat microphone file")
    mics = MicArray(cav3d.read_cav3d_mics(mic_files[0]))
    return Rig(cameras, mics, _room(info, folder), int(info["audio_fs"]), float(info["video_fps"]),
               folder.name, info)


def _rig_json(folder: Path) -> dict:
    path = folder / "rig.json"
    if not path.is_file():
        return {}
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CalibrationFormatError(path, f"not valid JSON ({exc})") from None


def _room(info: dict, folder: Path) -> tuple[torch.Tensor, torch.Tensor]:
    try:
        lo, hi = (np.asarray(info["room_bounds_m"][k], dtype=float) for k in ("lo", "hi"))
    except (KeyError, TypeError, ValueError):
        raise CalibrationFormatError(
            folder / "rig.json", "room_bounds_m: expected {lo: [x,y,z], hi: [x,y,z]}"
        ) from None
    if lo.shape != (3,) or hi.shape != (3,) or not (lo < hi).all():
        raise CalibrationFormatError(folder / "rig.json", f"room_bounds_m: expected lo < hi, got {lo}, {hi}")
    return torch.as_tensor(lo), torch.as_tensor(hi)
