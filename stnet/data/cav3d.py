"""The CAV3D layout (FBK, one camera above one 8-mic array, 15 fps video, 96 kHz audio), read as AV3T does.

Files under the dataset folder `root`, for sequence ``seq<NN>`` (NN two digits) and speaker k:

- `seq<NN>/cam5/<n>.jpg`: video frames, n the frame number (AV3T's ``%06d.jpg``).
- `seq<NN>/seq<NN>_MA0.wav`: the array's audio, one multichannel wav (AV3T's name; `audio` changes it).
- `CAV3D_AVsync_content.txt` (in `root` or `root/sync/`): one row per sequence, numbers separated by
  spaces or commas. Column 1 is the sequence number, columns 2-3 the first and last video frame, column
  5 the audio time (seconds of the wav) that video frame "column 2" shows, column 6 the audio end;
  columns 8-9, when present, the frame range AV3T tracks. Other columns are not read.
- `seq<NN>_id<k>.3dmouthgt` (under `seq<NN>/` or in `root`): 3D mouth, row r (1-based) = video frame
  r - 1, columns 3-5 = x, y, z world metres.
- calibration (`calibration` folder, default `root`): `C5SOT.mat` (sequences <= 21) or `C5MOT.mat`
  (>= 22) and `MA0_pos.mat`, read by `avgeom.load_rig`.

Clock: t = 0 is the wav's first sample; frame n is at ``t = audio_start + (n - first) / fps``. The 2D
mouth is the projection of the 3D mouth and `visible` is `Camera.is_visible` (inside the image, in front
of the camera); face boxes and speaking activity are unknown (NaN).
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np

import avgeom
from avgeom import Rig

from .files import DataFormatError, FileIndex, MissingFilesError, natural_key, number, read_rows
from .media import ImageFolderFrames, WavAudio
from .sequence import GroundTruth, StoredSequence

SYNC_FILE = "CAV3D_AVsync_content.txt"
CAMERA = "cam5"
LAST_SOT_SEQUENCE = 21
"""Sequences up to 21 use the SOT calibration of camera 5 (`C5SOT.mat`), later ones the MOT one."""


@dataclasses.dataclass(frozen=True)
class Cav3dSync:
    """One row of the sync file: video frame range, audio start/end (s), and AV3T's tracked range."""

    first_frame: int
    last_frame: int
    audio_start: float
    audio_end: float
    tracked: tuple[int, int] | None


def read_sync(path: Path, sequence: int) -> Cav3dSync:
    """The row of `sequence` in a `CAV3D_AVsync_content.txt` file."""
    for line, f in read_rows(path, 6):
        if number(path, line, "sequence (column 1)", f[0]) != sequence:
            continue
        first, last = (_whole(path, line, i, f[i]) for i in (1, 2))
        start, end = (float(number(path, line, f"column {i + 1}", f[i])) for i in (4, 5))
        if not (math.isfinite(start) and math.isfinite(end)):
            raise DataFormatError(path, f"columns 5-6: expected audio times in seconds, got {f[4]!r}, {f[5]!r}", line)
        tracked = tuple(_whole(path, line, i, f[i]) for i in (7, 8)) if len(f) >= 9 else None
        if last < first:
            raise DataFormatError(path, f"video frames {first}..{last}: the last precedes the first", line)
        return Cav3dSync(first, last, start, end, tracked)
    raise DataFormatError(path, f"no row for sequence {sequence} (column 1)")


def _whole(path: Path, line: int, i: int, text: str) -> int:
    """Field i (0-based) of a sync row: a whole frame number."""
    value = number(path, line, f"column {i + 1}", text)
    if not (math.isfinite(value) and value == int(value)):
        raise DataFormatError(path, f"column {i + 1}: expected a whole frame number, got {text!r}", line)
    return int(value)


def read_cav3d_mouth3d(path: Path) -> np.ndarray:
    """`seq<NN>_id<k>.3dmouthgt` -> (R, 3) world metres, row r = video frame r."""
    rows = [[number(path, line, name, text) for name, text in zip("xyz", f[2:5])] for line, f in read_rows(path, 5)]
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)


def read_cav3d_sequence(
    root: str | Path,
    sequence: int | str,
    calibration: str | Path | Rig | None = None,
    audio: str = "{seq}/{seq}_MA0.wav",
    frames: str = "{seq}/cam5",
) -> StoredSequence:
    """Open CAV3D sequence `sequence` (a number or "seq<NN>") of the dataset folder `root`.

    `audio` and `frames` are paths relative to `root` with ``{seq}`` for "seq<NN>". `calibration`: a Rig
    or a folder for `avgeom.load_rig` (default `root`). The sequence's rig holds the one camera, "cam5",
    with the sequence's calibration (SOT or MOT). All missing files are listed in one error.
    """
    root = Path(root)
    num = int(re.sub(r"^seq", "", str(sequence)))
    seq = f"seq{num:02d}"
    rig = calibration if isinstance(calibration, Rig) else avgeom.load_rig(calibration or root)
    which = "C5SOT" if num <= LAST_SOT_SEQUENCE else "C5MOT"
    if which not in rig.cameras:
        raise KeyError(f"calibration: {seq} needs camera {which} ({which}.mat); the rig has {', '.join(rig.cameras)}")
    rig = dataclasses.replace(rig, cameras={CAMERA: rig.cameras[which]})

    sync_path = next((p for p in (root / SYNC_FILE, root / "sync" / SYNC_FILE) if p.is_file()), None)
    wav, image_folder = root / audio.format(seq=seq), root / frames.format(seq=seq)
    images = sorted(image_folder.glob("*.jpg"), key=lambda p: natural_key(p.name)) if image_folder.is_dir() else []
    missing = [] if sync_path else [f"{SYNC_FILE} (or sync/{SYNC_FILE})"]
    missing += [] if wav.is_file() else [str(wav.relative_to(root))]
    missing += [] if images else [f"{image_folder.relative_to(root)}/*.jpg"]
    if missing:
        raise MissingFilesError(root, missing)

    sync = read_sync(sync_path, num)
    sound = WavAudio([wav], fs=rig.fs)
    if sound.num_channels != len(rig.mics):
        raise DataFormatError(wav, f"{sound.num_channels} channels, but the calibration has {len(rig.mics)} mics")
    numbers = np.array([_frame_number(p) for p in images], dtype=np.int64)
    times = {CAMERA: sync.audio_start + (numbers - sync.first_frame) / rig.fps}
    video = {CAMERA: ImageFolderFrames(image_folder, images)}
    gt_files = _gt_files(root, seq)
    camera = rig.cameras[CAMERA]

    def load_truth(cam: str) -> dict[str, GroundTruth]:
        return {person: _truth(read_cav3d_mouth3d(path), numbers, camera) for person, path in gt_files.items()}

    info = {"layout": "cav3d", "folder": str(root), "sync": dataclasses.asdict(sync), "calibration": which}
    return StoredSequence(seq, rig, sound, times, video, load_truth, info)


def _frame_number(path: Path) -> int:
    if not path.stem.isdigit():
        raise DataFormatError(path, "expected a frame number as the file name, e.g. 000123.jpg")
    return int(path.stem)


def _gt_files(root: Path, seq: str) -> dict[str, Path]:
    """person<k> -> `seq<NN>_id<k>.3dmouthgt`, searched under `root/seq<NN>` and in `root`."""
    pattern = rf"{seq}_id(\d+)\.3dmouthgt"
    found: dict[str, Path] = {}
    index = FileIndex(root / seq) if (root / seq).is_dir() else None
    for name, m in ({} if index is None else index.matching(pattern)).items():
        found[f"person{int(m.group(1))}"] = index.find(name)
    for path in sorted(root.glob(f"{seq}_id*.3dmouthgt")):
        if (m := re.fullmatch(pattern, path.name)) and f"person{int(m.group(1))}" not in found:
            found[f"person{int(m.group(1))}"] = path
    return dict(sorted(found.items(), key=lambda item: natural_key(item[0])))


def _truth(rows: np.ndarray, numbers: np.ndarray, camera: avgeom.Camera) -> GroundTruth:
    """Ground truth of the frames numbered `numbers` (F,) from 3D rows (R, 3), row n = frame n."""
    mouth3d = np.full((len(numbers), 3), np.nan)
    inside = (numbers >= 0) & (numbers < len(rows))
    mouth3d[inside] = rows[numbers[inside]]
    n, known = len(numbers), np.isfinite(mouth3d).all(-1)
    uv = np.full((n, 2), np.nan)
    visible = np.zeros(n, dtype=bool)
    if known.any():
        uv[known] = camera.project(mouth3d[known])
        visible[known] = camera.is_visible(mouth3d[known])
    return GroundTruth(mouth3d, uv, np.full((n, 4), np.nan), visible, np.full(n, np.nan))
