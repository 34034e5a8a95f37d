"""A rig: the calibrated cameras, the microphones and the facts of one recording set-up.

`load_rig("av16.3")` gives the built-in AV16.3 rig; `load_rig(folder)` reads a user's calibration folder
in the AV16.3 layout (`camera<c>.Pmat.cal` + `cam<c>.rad`, or `cam.mat`; `rigid010203.mat`; optional
`gt.mat` with measured mic positions) or the CAV3D layout (`C<c>SOT.mat` / `C<c>MOT.mat`, `MA0_pos.mat`).

The rig's other facts come from `rig.json`: image size, rates, the box of valid source positions, and
optionally the room's walls, the camera names, the sequence -> session map and the per-sequence depth
lists (see `calib/av163/rig.json`). A folder without its own `rig.json` uses its corpus's built-in one.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .camera import Camera
from .formats import av163, cav3d
from .formats.errors import CalibrationFormatError
from .grids import depth_list, room_mask
from .mics import MicArray

BUILT_IN_RIGS = {"av16.3": "av163", "cav3d": "cav3d"}
"""Built-in rig names -> their folder in `avgeom.calib`. Only "av16.3" ships its calibration; the CAV3D
folder holds the corpus facts a user's CAV3D calibration folder lacks (rates, room)."""

Box = tuple[torch.Tensor, torch.Tensor]
"""An axis-aligned box (lo (3,), hi (3,)) in world metres, float64."""


def rig_name(name: str | Path) -> str | None:
    """The canonical built-in rig name of `name` ("AV16.3", "av163" -> "av16.3"), or None if `name` is
    not a built-in rig (then it is a folder)."""
    key = str(name).strip().lower()
    key = {"av163": "av16.3"}.get(key, key)
    return key if key in BUILT_IN_RIGS else None


def calibration_folder(name: str) -> Path:
    """The installed folder of the built-in rig `name` ("av16.3")."""
    key = rig_name(name)
    if key is None:
        raise ValueError(f"name: no built-in rig {name!r}; built in: {', '.join(BUILT_IN_RIGS)}")
    return Path(str(resources.files("avgeom.calib") / BUILT_IN_RIGS[key]))


def sequence_key(sequence: str | Path) -> str:
    """The short AV16.3-style name of a sequence: ``"seq08-1p-0100"`` (or a path ending in it) -> ``"seq08"``.

    >>> sequence_key("data/seq24-2p-0111")
    'seq24'
    """
    m = re.search(r"(seq\d\d)[^/\\]*$", str(sequence))
    if not m:
        raise ValueError(f"sequence: expected a name like 'seq08-1p-0100', got {str(sequence)!r}")
    return m.group(1)


class Cameras(Mapping[str, Camera]):
    """The rig's cameras by name; asking for one it lacks raises a KeyError that lists those it has."""

    def __init__(self, cameras: Mapping[str, Camera], rig: str = "") -> None:
        self._cameras = dict(cameras)
        self._rig = rig

    def __getitem__(self, name: str) -> Camera:
        try:
            return self._cameras[name]
        except KeyError:
            have = ", ".join(self._cameras) or "no cameras"
            raise KeyError(f"camera {name!r}: rig {self._rig!r} has {have}") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._cameras)

    def __len__(self) -> int:
        return len(self._cameras)

    def __repr__(self) -> str:
        return f"Cameras({', '.join(self._cameras)})"


@dataclass
class Rig:
    """Cameras by name, microphones, rates and the set-up's facts.

    `source_box` (lo (3,), hi (3,)) world metres: the box of valid source positions (grid points outside
    it are masked). `room_box`: the room's walls, for simulation, or None if the rig file gives none.
    `fs` audio sample rate (Hz), `fps` video frame rate. `sessions`: sequence -> recording session.
    `info`: the whole `rig.json` as read.
    """

    cameras: Mapping[str, Camera]
    mics: MicArray
    source_box: Box
    fs: int
    fps: float
    name: str = ""
    room_box: Box | None = None
    sessions: Mapping[str, int] = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def in_source_box(self, points: Any) -> Any:
        """True for points (..., 3) strictly inside the source box (the reference's mask)."""
        return room_mask(points, self.source_box)

    def depths(self, sequence: str | Path, camera: str) -> torch.Tensor:
        """The depth list (D,) float64 metres of `camera` for a sequence ("seq24", "seq24-2p-0111" or a
        path), from the rig file's `depth_lists_m`; a sequence the table lacks (AV16.3's seq25, seq30, a
        simulated scene) gets the table's default sequence's list.

        >>> load_rig("av16.3").depths("seq08-1p-0100", "cam3")[:3].tolist()
        [2.1, 2.4, 2.7]
        """
        table = self.info.get("depth_lists_m")
        if table is None:
            raise ValueError(f"depths: rig {self.name!r} has no depth lists; pass depths (metres, camera frame)")
        try:
            key = sequence_key(sequence)
        except ValueError:
            key = table["default"]
        per_camera = table["sequences"].get(key, table["sequences"][table["default"]])
        if camera not in per_camera:
            raise ValueError(f"camera: rig {self.name!r} has no depth list for {camera!r}; "
                             f"it has {', '.join(per_camera)}")
        base, step = per_camera[camera]
        return depth_list(base, step, table["count"])


def load_rig(name_or_path: str | Path) -> Rig:
    """The built-in rig `"av16.3"`, or the calibration folder at `name_or_path`.

    >>> rig = load_rig("av16.3")
    >>> sorted(rig.cameras), tuple(rig.mics.positions.shape), rig.fs
    (['cam1', 'cam2', 'cam3'], (16, 3), 16000)
    """
    key = rig_name(name_or_path)
    if key == "av16.3":
        return _load_av163(calibration_folder(key), name=key)
    folder = Path(name_or_path)
    if not folder.is_dir():
        raise FileNotFoundError(f"load_rig: {folder} is neither a built-in rig with a calibration (av16.3) "
                                "nor a folder")
    if list(folder.glob("camera*.Pmat.cal")) or list(folder.glob("cam*.rad")) or (folder / "cam.mat").is_file():
        return _load_av163(folder, name=folder.name)
    if list(folder.glob("C*SOT.mat")) or list(folder.glob("C*MOT.mat")):
        return _load_cav3d(folder)
    raise FileNotFoundError(
        f"load_rig: no calibration found in {folder}: expected AV16.3 files (camera<c>.Pmat.cal with "
        "cam<c>.rad, or cam.mat, and rigid010203.mat) or CAV3D files (C5SOT.mat / C5MOT.mat, MA0_pos.mat)")


def _load_av163(folder: Path, name: str) -> Rig:
    info, info_path = _rig_info(folder, "av16.3")
    width = _positive_int(info_path, info, "image_size", "width")
    height = _positive_int(info_path, info, "image_size", "height")
    align = av163.read_rigid(folder / "rigid010203.mat")
    pmats = {p.name.removeprefix("camera").removesuffix(".Pmat.cal") for p in folder.glob("camera*.Pmat.cal")}
    rads = {p.name.removeprefix("cam").removesuffix(".rad") for p in folder.glob("cam*.rad")}
    if (folder / "cam.mat").is_file() and not pmats and not rads:
        raw = {f"cam{i + 1}": c for i, c in enumerate(av163.read_cam_mat(folder / "cam.mat"))}
    else:
        for c in sorted(rads ^ pmats):  # a camera with one of its two files: never dropped silently
            missing = f"camera{c}.Pmat.cal" if c in rads else f"cam{c}.rad"
            raise CalibrationFormatError(folder / missing, f"file not found (camera cam{c} has its other file)")
        raw = {f"cam{c}": av163.Av163Camera(av163.read_pmat(folder / f"camera{c}.Pmat.cal"),
                                            *av163.read_rad(folder / f"cam{c}.rad")) for c in sorted(pmats)}
    cameras = {n: Camera.from_pmat(c.pmat, c.K, c.kc, c.alpha_c, align, width, height, name=n)
               for n, c in raw.items()}
    gt = folder / "gt.mat"
    if not gt.is_file():
        gt = calibration_folder("av16.3") / "gt.mat"
        info["microphones"] = "nominal AV16.3 geometry (no gt.mat in the folder)"
    return _rig(cameras, MicArray(av163.read_mic_pos(gt)), info, info_path, name)


def _load_cav3d(folder: Path) -> Rig:
    info, info_path = _rig_info(folder, "cav3d")
    cameras = {}
    for f in sorted(list(folder.glob("C*SOT.mat")) + list(folder.glob("C*MOT.mat"))):
        c = cav3d.read_cav3d_camera(f)
        h, w = c.image_size
        cameras[f.stem] = Camera.from_opencv(c.K, c.kc, c.R, c.T, w, h, name=f.stem)
    mic_files = sorted(folder.glob("MA*_pos.mat"))
    if not mic_files:
        raise FileNotFoundError(f"load_rig: {folder} has CAV3D cameras but no MA*_pos.mat microphone file")
    return _rig(cameras, MicArray(cav3d.read_cav3d_mics(mic_files[0])), info, info_path, folder.name)


def _rig(cameras: dict[str, Camera], mics: MicArray, info: dict, path: Path, name: str) -> Rig:
    """Check the rig file's facts and assemble the rig."""
    listed = info.get("cameras")
    if listed is not None:
        if not (isinstance(listed, list) and all(isinstance(c, str) for c in listed)):
            raise CalibrationFormatError(path, f"cameras: expected a list of camera names, got {listed!r}")
        missing = [c for c in listed if c not in cameras]
        if missing:
            raise CalibrationFormatError(path, f"cameras: {', '.join(missing)} listed but their calibration "
                                               f"files are missing (found: {', '.join(cameras) or 'none'})")
    sessions = info.get("sequence_session", {})
    if not (isinstance(sessions, dict) and all(isinstance(v, int) for v in sessions.values())):
        raise CalibrationFormatError(path, "sequence_session: expected an object of sequence -> session number")
    _check_depth_lists(path, info.get("depth_lists_m"))
    room = _box(path, info, "room_m") if "room_m" in info else None
    return Rig(Cameras(cameras, name), mics, _box(path, info, "source_box_m"), _positive_int(path, info, "audio_fs"),
               _positive_float(path, info, "video_fps"), name, room, sessions, info)


def _rig_info(folder: Path, corpus: str) -> tuple[dict, Path]:
    """The folder's `rig.json`, or the corpus's built-in one, and its path."""
    path = folder / "rig.json"
    if not path.is_file():
        path = calibration_folder(corpus) / "rig.json"
    try:
        info = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CalibrationFormatError(path, f"not valid JSON ({exc})") from None
    if not isinstance(info, dict):
        raise CalibrationFormatError(path, f"expected a JSON object, got a {type(info).__name__}")
    return info, path


def _field(path: Path, info: dict, *keys: str) -> Any:
    value: Any = info
    for i, k in enumerate(keys):
        if not isinstance(value, dict) or k not in value:
            where = ".".join(keys[:i]) or "the file"
            raise CalibrationFormatError(path, f"{'.'.join(keys)}: missing (expected in {where})")
        value = value[k]
    return value


def _positive_float(path: Path, info: dict, *keys: str) -> float:
    value = _field(path, info, *keys)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise CalibrationFormatError(path, f"{'.'.join(keys)}: expected a finite number > 0, got {value!r}")
    return float(value)


def _positive_int(path: Path, info: dict, *keys: str) -> int:
    value = _positive_float(path, info, *keys)
    if value != int(value):
        raise CalibrationFormatError(path, f"{'.'.join(keys)}: expected a whole number, got {value!r}")
    return int(value)


def _box(path: Path, info: dict, key: str) -> Box:
    try:
        lo, hi = (np.asarray(_field(path, info, key, k), dtype=float) for k in ("lo", "hi"))
    except (TypeError, ValueError):
        raise CalibrationFormatError(path, f"{key}: expected {{lo: [x, y, z], hi: [x, y, z]}} metres") from None
    finite = np.isfinite(lo).all() and np.isfinite(hi).all()
    if lo.shape != (3,) or hi.shape != (3,) or not (finite and (lo < hi).all()):
        raise CalibrationFormatError(path, f"{key}: expected finite lo < hi of 3 coordinates each, got {lo}, {hi}")
    return torch.as_tensor(lo), torch.as_tensor(hi)


def _check_depth_lists(path: Path, table: Any) -> None:
    if table is None:
        return
    where = "depth_lists_m"
    ok = (isinstance(table, dict) and isinstance(table.get("count"), int) and table["count"] >= 1
          and isinstance(table.get("sequences"), dict) and table.get("default") in table["sequences"])
    if ok:
        for seq, cams in table["sequences"].items():
            ok = ok and isinstance(cams, dict) and all(
                isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) and x > 0 for x in v)
                for v in cams.values())
            if not ok:
                where = f"depth_lists_m.sequences.{seq}"
                break
    if not ok:
        raise CalibrationFormatError(path, f"{where}: expected {{count: n, default: seq, sequences: {{seq: "
                                           "{camera: [base, step]}}}} with base, step > 0 metres")
