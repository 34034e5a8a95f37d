"""The paper's evaluation protocols on the real corpora, run on a user's copy of AV16.3 or CAV3D.

- ``av16.3-sot``: seq08-1p-0100, seq11-1p-0100, seq12-1p-0100 on cam1-cam3 (one speaker; 2D and 3D MAE).
- ``av16.3-mot``: seq24-2p-0111, seq25-2p-0111, seq30-2p-1101 on cam1-cam3 (two speakers; MAE, MOTA, MOTP).
- ``cav3d``: seq14-seq19 (SOT2: one speaker beside a silent person) and seq22-seq26 (MOT), camera 5.

AV16.3 rules (the reference code's, as data in `stnet.data.av163.tables`): each camera is tracked over the
paper's frame range (`START_END`, 1-based first..last inclusive); the tracker starts from the ground-truth
face box of the frame before the first (the reference's template frame), which is not scored. The audio
is aligned to each camera by the paper's lag (`LAG_FRAMES`; seq25 and seq30, which the reference lacks,
by the corpus timecodes, `TIMECODE_LAG_FRAMES`); where the corpus's own timecodes disagree with the
table, the result says so. The 2D ground truth is the face-box centre of STNet's ``*_GT2D.txt`` files
(distributed with the STNet code, not with the corpus), the 3D one the corpus's mouth; 3D estimates get
the reference's -0.1 m in z (face centre to mouth). Where the corpus has a session's pixel shift
(``session<NN>_shift.mat``, AV3T's ``shift.cam(c).delta_x/delta_y``), each camera's principal point moves
by it, so projections land where AV3T's do (+shift after distortion; -shift before undistortion).

CAV3D rules: the frame range is the sync file's tracked range (its columns 8-9) or the whole sequence;
the corpus has no face boxes, so a 0.15 x 0.20 m box at the mouth's depth, centred on the projected mouth,
stands in (`stnet.data.view.FACE_SIZE_M`); the 2D ground truth is then the projected mouth. The paper
publishes no CAV3D depth list, so the methods that need depth planes (stnet, ao) need a rig that has one.

`open_protocol` checks the whole selection first and raises `IncompleteCorpusError` naming every missing
sequence, file and frame; `evaluate_protocol` scores it; `protocol_tables` lays the scores out like the
paper's tables with its published numbers (`stnet.paper_results`) beside ours.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence as Seq
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.io import loadmat
from scipy.io.matlab import MatReadError
from tqdm import tqdm

import avgeom
from avgeom import Camera, Rig, sequence_key

from .data import DataFormatError, MissingFilesError, default_depths, read_av163_sequence, read_cav3d_sequence
from .data.av163.tables import CAMERAS, FPS, LAG_FRAMES, TIMECODE_LAG_FRAMES, start_end
from .data.cav3d import CAMERA as CAV3D_CAMERA
from .data.view import SequenceView
from .evaluate import METHODS, _fmt, _mean, ground_truth, run_method, score
from .model import STNet
from .paper_results import OTHER_TRACKERS, OUR_COUNTERPART, PUBLISHED
from .tracker import TrackerConfig

NEEDS_DEPTHS = ("stnet", "ao")
"""Methods that sample depth planes (and so need the rig's depth list)."""


@dataclass(frozen=True)
class Protocol:
    """A corpus's test sequences and cameras; `z_offset_m` is added to every 3D estimate's z."""

    name: str
    corpus: str
    sequences: tuple[str, ...]
    cameras: tuple[str, ...]
    z_offset_m: float = 0.0

    def kind(self, sequence: str) -> str:
        """"SOT" or "MOT": the paper's table a sequence belongs to."""
        if self.corpus == "cav3d":
            return "SOT" if _cav3d_number(sequence) <= 21 else "MOT"
        return "SOT" if self.name.endswith("sot") else "MOT"


PROTOCOLS = {
    "av16.3-sot": Protocol("av16.3-sot", "av16.3", ("seq08-1p-0100", "seq11-1p-0100", "seq12-1p-0100"), CAMERAS,
                           z_offset_m=-0.1),
    "av16.3-mot": Protocol("av16.3-mot", "av16.3", ("seq24-2p-0111", "seq25-2p-0111", "seq30-2p-1101"), CAMERAS,
                           z_offset_m=-0.1),
    "cav3d": Protocol("cav3d", "cav3d", tuple(f"seq{n}" for n in (*range(14, 20), *range(22, 27))), (CAV3D_CAMERA,)),
}


class IncompleteCorpusError(FileNotFoundError):
    """The corpus copy lacks what the protocol needs; `problems` lists each missing sequence, file or frame."""

    def __init__(self, protocol: str, root: Path, problems: list[str]) -> None:
        super().__init__(f"{protocol}: the corpus at {root} is incomplete ({len(problems)} problem(s)):\n  "
                         + "\n  ".join(problems))
        self.problems = problems


def protocol(name: str) -> Protocol:
    if name not in PROTOCOLS:
        raise ValueError(f"protocol: expected one of {', '.join(PROTOCOLS)}, got {name!r}")
    return PROTOCOLS[name]


def _cav3d_number(sequence: str) -> int:
    return int(sequence_key(sequence).removeprefix("seq"))


def _selected(items: tuple[str, ...], wanted: Seq[str] | None, what: str, key=lambda s: s) -> list[str]:
    if wanted is None:
        return list(items)
    unknown = [w for w in wanted if w not in {key(i) for i in items} | set(items)]
    if unknown:
        raise ValueError(f"{what}: {unknown} not in the protocol's {', '.join(items)}")
    return [i for i in items if i in wanted or key(i) in wanted]


# --- opening the corpus ----------------------------------------------------------------------------------


def open_protocol(name: str, root: str | Path, sequences: Seq[str] | None = None, cameras: Seq[str] | None = None,
                  max_frames: int | None = None) -> list[SequenceView]:
    """The protocol's sequences under `root`, each a `SequenceView` over the protocol's frame range (its
    first frame is the template frame, not scored). `sequences` ("seq08" or the full name) and `cameras`
    select a subset; `max_frames` keeps only the first frames of each range (a quick check).

    Raises `IncompleteCorpusError` listing everything missing in the selection."""
    p = protocol(name)
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"--data {root}: not a folder")
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"max_frames: expected at least 1, got {max_frames}")
    seqs = _selected(p.sequences, sequences, "sequences", sequence_key)
    cams = _selected(p.cameras, cameras, "cameras")
    problems: list[str] = []
    opener = _open_av163 if p.corpus == "av16.3" else _open_cav3d
    views = [v for s in seqs if (v := opener(root, s, cams, max_frames, problems)) is not None]
    if problems:
        raise IncompleteCorpusError(name, root, problems)
    return views


def _open_av163(root: Path, seq: str, cams: list[str], max_frames: int | None,
                problems: list[str]) -> SequenceView | None:
    folder = next((f for f in (root / seq, *root.glob(f"*/{seq}")) if f.is_dir()), None)
    if folder is None:
        problems.append(f"{seq}: no folder {seq}/ (looked in {root} and its sub-folders)")
        return None
    rig = avgeom.load_rig("av16.3")
    short = sequence_key(seq)
    shift_file = _find(f"session{rig.sessions.get(short, 0):02d}_shift.mat", root, folder)
    if shift_file is not None:
        rig = shifted_rig(rig, read_session_shift(shift_file))
    try:
        base = read_av163_sequence(folder, rig=rig)
    except (MissingFilesError, DataFormatError) as exc:
        problems.append(f"{seq}: {exc}")
        return None
    lags = LAG_FRAMES.get(short) or TIMECODE_LAG_FRAMES[short]
    ranges, times, notes = {}, {}, []
    for cam in cams:
        if cam not in base.cameras:
            problems.append(f"{seq} {cam}: no {seq}_timings_{cam} (the camera is missing)")
            continue
        first, last = start_end(short, cam)
        if max_frames is not None:
            last = min(last, first + max_frames - 1)
        if base.num_frames(cam) <= last:
            problems.append(f"{seq} {cam}: {base.num_frames(cam)} frames, the protocol tracks frames "
                            f"{first + 1}..{last + 1} (1-based)")
            continue
        if not _has_face_boxes(base, cam, first - 1):
            problems.append(f"{seq} {cam}: no face box on frame {first} (1-based) in {seq}_{cam}_GT2D.txt or "
                            f"{seq}_{cam}-person<p>_GT2D.txt (STNet's ground truth files)")
            continue
        lag = lags[CAMERAS.index(cam)] / FPS
        if abs(base.offset(cam) - lag) > 0.5 / FPS:
            notes.append(f"{cam}: the corpus timecodes put frame 1 at {base.offset(cam):+.2f} s on the audio "
                         f"clock, the paper's lag is {lag:+.2f} s (used)")
        ranges[cam] = (first - 1, last)
        times[cam] = lag + np.arange(base.num_frames(cam)) / FPS
    if not ranges:
        return None
    view = SequenceView(base, ranges, times)
    view.info.update(protocol_notes=notes, session_shift=None if shift_file is None else str(shift_file))
    return view


def _open_cav3d(root: Path, seq: str, cams: list[str], max_frames: int | None,
                problems: list[str]) -> SequenceView | None:
    try:
        base = read_cav3d_sequence(root, seq)
    except (MissingFilesError, DataFormatError, FileNotFoundError, KeyError) as exc:
        problems.append(f"{seq}: {exc}")
        return None
    cam = CAV3D_CAMERA
    times = base.frame_times(cam)
    sync = base.info["sync"]
    tracked = sync["tracked"] or (sync["first_frame"] + 1, sync["first_frame"] + len(times) - 1)
    first, last = (int(np.searchsorted(times, sync["audio_start"] + (n - sync["first_frame"]) / base.rig.fps - 1e-6))
                   for n in tracked)
    last = min(last, len(times) - 1) if max_frames is None else min(last, first + max_frames - 1, len(times) - 1)
    if not 1 <= first <= last:
        problems.append(f"{seq}: the tracked frames {tracked[0]}..{tracked[1]} are not within its video")
        return None
    if not base.truth(cam):
        problems.append(f"{seq}: no {seq}_id<k>.3dmouthgt ground truth file")
        return None
    return SequenceView(base, {cam: (first - 1, last)}, face_boxes_from_mouth=True)


def _has_face_boxes(sequence, cam: str, frame: int) -> bool:
    return any(np.isfinite(g.face_box[frame]).all() for g in sequence.truth(cam).values())


def _find(name: str, *folders: Path) -> Path | None:
    """`name` in the first folder holding it, looking in each folder and its sub-folders two levels down."""
    for folder in folders:
        for pattern in (name, f"*/{name}", f"*/*/{name}"):
            found = sorted(folder.glob(pattern))
            if found:
                return found[0]
    return None


# --- session shifts --------------------------------------------------------------------------------------


def read_session_shift(path: str | Path) -> dict[str, tuple[float, float]]:
    """``session<NN>_shift.mat`` -> {"cam<c>": (delta_x, delta_y)} pixels, from ``shift.cam(c)``."""
    path = Path(path)
    try:
        cams = np.atleast_1d(loadmat(path, squeeze_me=True, struct_as_record=False)["shift"].cam)
        return {f"cam{c + 1}": (float(s.delta_x), float(s.delta_y)) for c, s in enumerate(cams)}
    except (KeyError, AttributeError, TypeError, ValueError, OSError, MatReadError) as exc:
        raise DataFormatError(path, f"expected a struct shift with shift.cam(c).delta_x, .delta_y ({exc})") from None


def shifted_rig(rig: Rig, shifts: dict[str, tuple[float, float]]) -> Rig:
    """`rig` with each camera of `shifts` moved by (dx, dy) pixels after distortion (principal point + shift)."""
    cameras = dict(rig.cameras)
    for name, (dx, dy) in shifts.items():
        if name in cameras:
            c = cameras[name]
            K = c.K.clone()
            K[0, 2] += dx
            K[1, 2] += dy
            cameras[name] = Camera(K, c.dist, c.extrinsic, c.width, c.height, c.name)
    return dataclasses.replace(rig, cameras=cameras)


# --- scoring ---------------------------------------------------------------------------------------------


def evaluate_protocol(name: str, views: list[SequenceView], model: STNet | None, methods: Seq[str] = METHODS,
                      config: TrackerConfig | None = None, progress: bool = True) -> list[dict]:
    """One score row per view x camera x method (`stnet.evaluate.score`), the template frame not scored."""
    p = protocol(name)
    config = dataclasses.replace(config or TrackerConfig(), z_offset_m=p.z_offset_m)
    pairs = [(v, c) for v in views for c in v.cameras]
    for view, cam in pairs:
        if set(methods) & set(NEEDS_DEPTHS):
            try:
                default_depths(view, cam)
            except ValueError:
                raise ValueError(f"{name}: methods {', '.join(NEEDS_DEPTHS)} need depth planes and no depth list is "
                                 f"known for {view.name} {cam} (the paper publishes none for CAV3D); run with "
                                 f"--methods {','.join(m for m in methods if m not in NEEDS_DEPTHS)}") from None
    rows = []
    with tqdm(total=len(pairs) * len(methods), desc=name, unit="run", disable=not progress) as bar:
        for view, cam in pairs:
            truth = ground_truth(view, cam)
            for a in (truth.uv, truth.diagonal, truth.xyz):
                a[0] = np.nan  # the template frame
            for method in methods:
                bar.set_postfix_str(f"{sequence_key(view.name)} {cam} {method}")
                row = score(view, cam, run_method(method, model, view, cam, config), method, truth)
                row["kind"] = p.kind(view.name)
                row["frames"] = len(view.frame_times(cam)) - 1
                rows.append(row)
                bar.update()
    return rows


METRICS = {"SOT": (("mae_px", "2D MAE (px)"), ("mae_3d_m", "3D MAE (m)")),
           "MOT": (("mae_px", "MAE (px)"), ("mota", "MOTA (%)"), ("motp_px", "MOTP (px)"))}


def protocol_tables(name: str, rows: list[dict], complete: bool) -> str:
    """Markdown: per kind and metric, a table of sequence x camera rows with our methods, each beside the
    paper's number for the same tracker, then the paper's other trackers; an average row last. `complete`:
    the rows cover the whole protocol (then the paper's printed averages are shown; otherwise the mean
    of its per-row numbers over the same rows, where it has them)."""
    methods = list(dict.fromkeys(r["method"] for r in rows))
    out = []
    for kind, metrics in METRICS.items():
        sel = [r for r in rows if r["kind"] == kind]
        if sel:
            paper = _Published(PUBLISHED[name].get(kind, {"rows": {}, "average": {}}),
                               list(dict.fromkeys((r["sequence"], r["camera"]) for r in sel)), complete)
            for metric, label in metrics:
                out += [f"### {kind}: {label}", "", *_metric_table(sel, methods, metric, paper), ""]
    out.append("Ours: this run (" + ", ".join(f"`{m}`" for m in methods) + "). \"(paper)\": the STNet paper's "
               "published numbers for the same sequence and camera; its average row is "
               + ("the paper's printed average." if complete else
                  "the mean of the paper's per-row numbers over these rows (\"–\" where it prints only an average)."))
    return "\n".join(out)


@dataclass
class _Published:
    """The paper's numbers of one table: rows {(short seq, cam): {tracker: {metric: v}}}, averages, for the
    (sequence, camera) `keys` of a run; `complete` selects the printed averages."""

    table: dict
    keys: list[tuple[str, str]]
    complete: bool

    def value(self, tracker: str, metric: str, key: tuple[str, str] | None) -> float | None:
        """The number for `key` (sequence, camera), or for the average row when None."""
        if key is not None:
            return self.table["rows"].get((sequence_key(key[0]), key[1]), {}).get(tracker, {}).get(metric)
        if self.complete:
            return self.table["average"].get(tracker, {}).get(metric)
        values = [self.value(tracker, metric, k) for k in self.keys]
        return None if any(v is None for v in values) else float(np.mean(values))

    def shows(self, tracker: str, metric: str) -> bool:
        return any(self.value(tracker, metric, k) is not None for k in [*self.keys, None])


def _metric_table(rows: list[dict], methods: list[str], metric: str, paper: _Published) -> list[str]:
    cell = {(r["sequence"], r["camera"], r["method"]): r for r in rows}
    columns: list[tuple[str, str, str]] = []  # (header, our method or "", paper tracker or "")
    for m in methods:
        if all(not math.isfinite(cell[(s, c, m)][metric]) for s, c in paper.keys if (s, c, m) in cell):
            continue  # e.g. an image-only method in the 3D table
        columns.append((m, m, ""))
        twin = OUR_COUNTERPART.get(m)
        if twin and paper.shows(twin, metric):
            columns.append((f"{twin} (paper)", "", twin))
    columns += [(f"{t} (paper)", "", t) for t in OTHER_TRACKERS if paper.shows(t, metric)]
    lines = ["| sequence | camera | " + " | ".join(h for h, _, _ in columns) + " |",
             "|---|---|" + "---:|" * len(columns)]
    for s, c in paper.keys:
        vals = [_fmt(cell.get((s, c, m), {}).get(metric)) if m else _fmt(paper.value(t, metric, (s, c)))
                for _, m, t in columns]
        lines.append(f"| {s} | {c} | " + " | ".join(vals) + " |")
    avg = [_fmt(_mean([cell[(s, c, m)][metric] for s, c in paper.keys if (s, c, m) in cell])) if m
           else _fmt(paper.value(t, metric, None)) for _, m, t in columns]
    return [*lines, "| **average** | | " + " | ".join(avg) + " |"]


__all__ = ["PROTOCOLS", "IncompleteCorpusError", "Protocol", "evaluate_protocol", "open_protocol",
           "protocol_tables", "read_session_shift", "shifted_rig"]
