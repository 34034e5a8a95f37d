"""The evaluation protocol of `stnet eval`: every method x sequence x camera, the paper's metrics, a
table like the paper's.

Ground truth per (sequence, camera): the 2D position is the face-box centre (the reference code's 2D
ground truth, on which the paper's numbers were computed: docs/decisions.md, D18) on frames where the
person is visible; 3D is the mouth. Each method starts from each person's first ground-truth face box.
Methods: `stnet` (the tracker), `vo` (visual branch alone), `ao` (full-image stGCF peak, one estimate
per frame, shared by every person), `gcf` (plain GCF peak on a 10 cm lattice over the room, projected
into the camera; also shared), `csrt` (OpenCV's CSRT), `pf` (an audio-visual particle filter in 3D,
docs/peers.md). Sequences with one person go to the SOT table (2D
MAE px, 3D MAE m, ACC: the share of frames whose error is at most half the face-box diagonal), the
others to the MOT table (MAE, MOTA, MOTP with the gate diag/15; MOTA by the standard CLEAR rule, and in
the JSON also by the paper's identity-fixed rule where one estimate exists per person).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import NamedTuple

import numpy as np
from tqdm import tqdm

from .baselines import track_csrt, track_gcf3d, track_pf, track_stgcf, track_visual
from .data import Sequence, default_depths
from .metrics import acc, clear_mot, image_gate, mae
from .model import STNet
from .multicam import FusionConfig, fuse, track_cameras
from .schema import METRIC_UNITS
from .tracker import TrackerConfig, initial_boxes, track_sequence
from .tracks import Track

METHODS = ("stnet", "vo", "ao", "gcf", "csrt", "pf")

METHOD_DESCRIPTIONS = {
    "stnet": "the STNet tracker (audio-visual fusion, the paper's Algorithm 2); 3D = the audio's depth along "
             "the camera ray, Kalman-filtered (--depth dkmax: back-projected at the acoustic peak's depth plane)",
    "vo": "visual only: the STNet visual branch with the fixed initial template (the paper's VO)",
    "ao": "audio only: the peak of the full-image stGCF, refined in 3D and Kalman-filtered, one estimate per "
          "frame for everyone (--depth dkmax: on the depth planes, the paper's AO)",
    "gcf": "audio only: the peak of the plain GCF on a 10 cm lattice over the room, projected into the camera "
           "(the paper's GCF localisation row)",
    "csrt": "OpenCV's CSRT correlation-filter tracker from the same initial face box (a visual peer)",
    "pf": "an audio-visual particle filter in 3D: colour histograms and the GCF at each particle, fused by "
          "their reliability (a classical peer, docs/peers.md)",
    "stnet-fused": "the stnet tracks of every camera of the sequence fused into one 3D track per speaker "
                   "(`stnet.multicam`), projected back into each camera (`--fuse`)",
    "stnet-multicam": "each camera's own STNet tracker while the cameras are tracked in step and a camera that "
                      "strays from the others' fused point is recentred on it (`--fuse`, `--feedback on`, or "
                      "`single`: only while one speaker is tracked)",
}
"""What each method name in the tables means (the legend of metrics.md and results.md)."""


def method_legend(rows: list[dict]) -> str:
    """Markdown legend of the method names in `rows`, one `- name: description` line each."""
    names = dict.fromkeys(r["method"] for r in rows)
    return "Methods:\n\n" + "\n".join(f"- `{m}`: {METHOD_DESCRIPTIONS.get(m, '(no description)')}" for m in names)


AXIS_UNITS = {f"mae_{a}_m": f"mean absolute error of world {a}, metres" for a in "xyz"}
"""Units of the per-axis 3D errors of a score row."""


def metrics_document(rows: list[dict]) -> dict:
    """The JSON document of score rows: their units, the method legend and the rows."""
    return {"units": {**METRIC_UNITS, **AXIS_UNITS}, "methods": {m: METHOD_DESCRIPTIONS.get(m, "") for m in
                                                dict.fromkeys(r["method"] for r in rows)}, "rows": rows}


class Truth(NamedTuple):
    """Ground truth of one (sequence, camera): persons with face boxes, 2D face-box centres (F, K, 2) px and
    face-box diagonals (F, K) px, 3D mouths (F, K, 3) m; NaN where the person is not visible."""

    persons: list[str]
    uv: np.ndarray
    diagonal: np.ndarray
    xyz: np.ndarray


def ground_truth(sequence: Sequence, cam: str) -> Truth:
    """The `Truth` of `cam`: every person with a face box on some frame."""
    truth = {p: g for p, g in sorted(sequence.truth(cam).items()) if np.isfinite(g.face_box).all(1).any()}
    persons = list(truth)
    f = sequence.num_frames(cam)
    gt2d, gt3d = np.full((f, len(persons), 2), np.nan), np.full((f, len(persons), 3), np.nan)
    diagonal = np.full((f, len(persons)), np.nan)
    for k, p in enumerate(persons):
        g = truth[p]
        centre = g.face_box[:, :2] + g.face_box[:, 2:] / 2
        gt2d[:, k] = np.where(g.visible[:, None], centre, np.nan)
        gt3d[:, k] = np.where(g.visible[:, None], g.mouth3d, np.nan)
        diagonal[:, k] = np.where(g.visible, np.hypot(g.face_box[:, 2], g.face_box[:, 3]), np.nan)
    return Truth(persons, gt2d, diagonal, gt3d)


def run_method(method: str, model: STNet | None, sequence: Sequence, cam: str,
               config: TrackerConfig | None = None) -> list[Track]:
    """Run one method on (sequence, camera) from the ground-truth initial boxes; `config` is the STNet
    tracker's (default `TrackerConfig()`)."""
    if method not in METHODS:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if method == "stnet":
        return track_sequence(model, sequence, cam, config=config, progress=False)
    if method == "ao":
        paper = config is not None and config.depth == "dkmax"  # the paper's depth for AO too
        return [track_stgcf(sequence, cam, default_depths(sequence, cam), depth="planes" if paper else "ray")]
    if method == "gcf":
        return [track_gcf3d(sequence, cam)]
    if method == "pf":
        return track_pf(sequence, cam, initial_boxes(sequence, cam))
    tracks = []
    for person, (first, box) in initial_boxes(sequence, cam).items():
        if method == "vo":
            tracks.append(track_visual(model, sequence, cam, box, first, person))
        else:
            frames = (sequence.frame(cam, i) for i in range(first, sequence.num_frames(cam)))
            tracks.append(track_csrt(frames, sequence.frame_times(cam)[first:], box, person, first))
    return tracks


def estimates(tracks: list[Track], persons: list[str], frames: int) -> tuple[np.ndarray, np.ndarray]:
    """(F, K, 2) and (F, K, 3) estimates per person; a track named after no person (audio-only) is
    copied to every person."""
    uv, xyz = np.full((frames, len(persons), 2), np.nan), np.full((frames, len(persons), 3), np.nan)
    for tr in tracks:
        cols = [persons.index(tr.speaker)] if tr.speaker in persons else range(len(persons))
        for k in cols:
            uv[tr.frames, k] = tr.uv
            xyz[tr.frames, k] = tr.xyz
    return uv, xyz


def score(sequence: Sequence, cam: str, tracks: list[Track], method: str, truth: Truth | None = None) -> dict:
    """The metrics of `tracks` on (sequence, camera); `truth` is its `ground_truth` (computed if None)."""
    persons, gt2d, diagonal, gt3d = truth or ground_truth(sequence, cam)
    uv, xyz = estimates(tracks, persons, len(gt2d))
    cam_ = sequence.rig.cameras[cam]
    gate = image_gate(cam_.width, cam_.height)
    row = {"sequence": sequence.name, "camera": cam, "method": method, "persons": len(persons),
           "mae_px": mae(uv, gt2d), "mae_3d_m": mae(xyz, gt3d), "acc": acc(uv, gt2d, diagonal)}
    row.update({f"mae_{a}_m": mae(xyz[..., k:k + 1], gt3d[..., k:k + 1]) for k, a in enumerate("xyz")})
    # MOT: only frames with ground truth count; estimates on frames without it are not judged
    one_per_target = all(t.speaker in persons for t in tracks)  # else audio only: one estimate per frame
    if one_per_target:
        hyp = np.where(np.isfinite(gt2d), uv, np.nan)
    else:  # one audio estimate per frame with any ground truth
        hyp = np.where(np.isfinite(gt2d).all(-1).any(-1)[:, None, None], uv[:, :1], np.nan)
    clear = clear_mot(gt2d, hyp, gate)
    row.update({"mota": clear.mota, "motp_px": clear.motp, "fp": clear.fp, "fn": clear.fn, "ids": clear.ids})
    row["mota_paper"] = clear_mot(gt2d, hyp, gate, rule="paper").mota if one_per_target else math.nan
    return row


class Run(NamedTuple):
    """One method's tracks on one view, with the view's ground truth."""

    sequence: Sequence
    camera: str
    method: str
    tracks: list[Track]
    truth: Truth


def runs(views: list[tuple[Sequence, str]], model: STNet | None, methods: tuple[str, ...] = METHODS,
         progress: bool = True, config: TrackerConfig | None = None) -> Iterator[Run]:
    """Every method on every (sequence, camera) view, in order, with a progress bar."""
    with tqdm(total=len(views) * len(methods), desc="eval", unit="run", disable=not progress) as bar:
        for seq, cam in views:
            truth = ground_truth(seq, cam)
            for method in methods:
                yield Run(seq, cam, method, run_method(method, model, seq, cam, config), truth)
                bar.update()


def fused_runs(stnet_runs: list[Run], model: STNet, fusion: FusionConfig | None = None,
               config: TrackerConfig | None = None) -> Iterator[Run]:
    """The "stnet-fused" runs: per sequence, its cameras among `stnet_runs` fused into one 3D track per
    speaker, one run per camera with the fused tracks projected into it. With `fusion.feedback` "on" or
    "single" the cameras are tracked again in step (`stnet.multicam.track_cameras`), and each camera's own
    tracks of that run follow as "stnet-multicam"; with "off" the runs' tracks are fused
    (`stnet.multicam.fuse`)."""
    fusion = fusion or FusionConfig()
    groups: dict[str, list[Run]] = {}
    for r in stnet_runs:
        groups.setdefault(r.sequence.name, []).append(r)
    for group in groups.values():
        sequence, cameras = group[0].sequence, [r.camera for r in group]
        single = None
        if fusion.feedback != "off":
            fused, single = track_cameras(model, sequence, cameras, config=config, fusion=fusion, progress=False)
        else:
            z_offset = (config or TrackerConfig.for_model(model)).z_offset_m
            fused = fuse({r.camera: r.tracks for r in group}, sequence.rig,
                         {c: sequence.frame_times(c) for c in cameras}, fusion, z_offset)
        for r in group:
            yield Run(r.sequence, r.camera, "stnet-fused", fused.per_camera[r.camera], r.truth)
        for r in group if single is not None else ():
            yield Run(r.sequence, r.camera, "stnet-multicam", single[r.camera], r.truth)


def axis_table(rows: list[dict]) -> str:
    """Markdown: the 3D MAE and its x, y, z parts (m) per method, averaged over the SOT and the MOT rows
    (methods without 3D left out)."""
    out = ["### 3D error per axis (m)", "", "| method | kind | 3D | x | y | z |", "|---|---|---|---|---|---|"]
    for m in dict.fromkeys(r["method"] for r in rows):
        for kind, keep in (("SOT", lambda r: r["persons"] == 1), ("MOT", lambda r: r["persons"] > 1)):
            sel = [r for r in rows if r["method"] == m and keep(r)]
            values = [_mean([r.get(k, math.nan) for r in sel]) for k in ("mae_3d_m", *AXIS_UNITS)]
            if sel and math.isfinite(values[0]):
                out.append(f"| {m} | {kind} | " + " | ".join(_fmt(v) for v in values) + " |")
    return "\n".join(out) + "\n" if len(out) > 4 else ""


def evaluate(sequences: list[Sequence], model: STNet, cameras: list[str] | None = None,
             methods: tuple[str, ...] = METHODS, progress: bool = True,
             config: TrackerConfig | None = None) -> list[dict]:
    """One score row (see `score`) per sequence x camera x method."""
    views = [(s, c) for s in sequences for c in (cameras or s.cameras)]
    return [score(r.sequence, r.camera, r.tracks, r.method, r.truth)
            for r in runs(views, model, methods, progress, config)]


def tables(rows: list[dict]) -> str:
    """Markdown: SOT and MOT tables per sequence x camera, one column group per method, and averages."""
    methods = list(dict.fromkeys(r["method"] for r in rows))
    out = []
    sot = (("mae_px", "MAE px"), ("mae_3d_m", "3D m"), ("acc", "ACC %"))
    for kind, keep, metrics in (("SOT", lambda r: r["persons"] == 1, sot),
                                ("MOT", lambda r: r["persons"] > 1,
                                 (("mae_px", "MAE px"), ("mota", "MOTA"), ("motp_px", "MOTP px")))):
        sel = [r for r in rows if keep(r)]
        if not sel:
            continue
        keys = list(dict.fromkeys((r["sequence"], r["camera"]) for r in sel))
        head = [f"{m} {label}" for m in methods for _, label in metrics]
        out += [f"### {kind}", "", "| sequence | camera | " + " | ".join(head) + " |",
                "|---|---|" + "---|" * len(head)]
        cell: dict[tuple, dict] = {(r["sequence"], r["camera"], r["method"]): r for r in sel}
        for s, c in keys:
            vals = [_fmt(cell.get((s, c, m), {}).get(k)) for m in methods for k, _ in metrics]
            out.append(f"| {s} | {c} | " + " | ".join(vals) + " |")
        avg = [_fmt(_mean([cell[(s, c, m)][k] for s, c in keys if (s, c, m) in cell])) for m in methods
               for k, _ in metrics]
        out += ["| **average** | | " + " | ".join(avg) + " |", ""]
    return "\n".join(out)


def _mean(values: list[float]) -> float:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.mean(v)) if v else math.nan


def _fmt(v: float | None) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{v:.3f}" if abs(v) < 1 else f"{v:.2f}"
