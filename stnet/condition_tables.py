"""Per-condition scores of `stnet eval`: every method inside each condition's windows and outside them.

A simulated sequence labels, per camera, frame and person, the conditions that make tracking hard there
(`stnet.sim.read_conditions`: dark, occlusion, interferer, ...; phase "on" while the condition holds and
"after" for the recovery frames that follow an occlusion or an exit). For each condition of a view and
each method, the view's ground truth is split in two and scored as the overall table is (`score`):

- inside: the (frame, person) instances the condition affects, phases "on" and "after";
- outside: the other instances of the same view (so a condition is compared on its own scenes).

Tables, one per condition and kind (SOT: one person; MOT: several), a row per method: MAE and ACC (SOT)
or MAE, MOTA and IDS (MOT) inside and outside, averaged over the views that have the condition (IDS
summed), and the ground-truth instances judged inside; first a summary, a row per condition: each
method's MAE inside, averaged over all the views that have the condition (SOT and MOT together).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from .data import Sequence
from .data.view import SequenceView
from .evaluate import Truth, _fmt, _mean, score
from .sim.labels import ConditionLabels, empty_labels, read_conditions
from .tracks import Track

WINDOWS = ("inside", "outside")
_LABEL_FIELDS = ("camera", "person", "condition", "modality", "phase")


def view_labels(sequence: Sequence, cam: str) -> ConditionLabels:
    """The condition labels of camera `cam`, indexed by the sequence's own frames: those stored with a
    sequence read from a folder (`info["folder"]`), shifted to a `SequenceView`'s range; none otherwise."""
    folder = getattr(sequence, "info", {}).get("folder")
    if not folder:
        return empty_labels()
    labels = read_conditions(folder)
    first, last = sequence.ranges[cam] if isinstance(sequence, SequenceView) else (0, sequence.num_frames(cam) - 1)
    rows = (labels.camera == cam) & (labels.frame >= first) & (labels.frame <= last)
    return ConditionLabels(labels.frame[rows] - first, *(getattr(labels, f)[rows] for f in _LABEL_FIELDS))


def masked(truth: Truth, keep: np.ndarray) -> Truth:
    """`truth` with the (frame, person) instances where `keep` (F, K) is False made unknown (NaN)."""
    k = keep[..., None]
    return Truth(truth.persons, np.where(k, truth.uv, np.nan), np.where(keep, truth.diagonal, np.nan),
                 np.where(k, truth.xyz, np.nan))


def condition_scores(sequence: Sequence, cam: str, tracks: list[Track], method: str, truth: Truth,
                     labels: ConditionLabels) -> list[dict]:
    """Score rows of `tracks` inside and outside each condition of `labels` (`view_labels`) on this view:
    the `score` row plus "condition", "modality", "window" and "instances" (ground-truth instances judged)."""
    rows = []
    frames = len(truth.uv)
    has_gt = np.isfinite(truth.uv).all(-1)
    for condition in labels.conditions:
        inside = np.stack([labels.mask(cam, condition, p, frames) for p in truth.persons], axis=1) \
            if truth.persons else np.zeros((frames, 0), dtype=bool)
        if not inside.any():
            continue
        modality = str(labels.modality[labels.condition == condition][0])
        for window, keep in zip(WINDOWS, (inside, ~inside)):
            row = score(sequence, cam, tracks, method, masked(truth, keep))
            row.update(condition=condition, modality=modality, window=window, instances=int((keep & has_gt).sum()))
            rows.append(row)
    return rows


def condition_tables(rows: Iterable[dict]) -> str:
    """Markdown: one table per condition and kind (SOT / MOT), a row per method, inside vs outside."""
    rows = list(rows)
    if not rows:
        return ""
    methods = list(dict.fromkeys(r["method"] for r in rows))
    out = ["## Per condition", "",
           "Inside: the (frame, person) instances the condition affects (phases on and after); outside: the "
           "other instances of the same views. Mean over views (IDS: sum); instances: ground truth judged "
           "inside, summed over views.", "", "MAE px inside, mean over every view with the condition (SOT and "
           "MOT together):", "", "| condition | modality | views | " + " | ".join(methods) + " |",
           "|---|---|---|" + "---|" * len(methods)]
    def mean(values: list) -> str:
        return _fmt(_mean(values))

    for condition in sorted(dict.fromkeys(r["condition"] for r in rows)):
        inside = [r for r in rows if r["condition"] == condition and r["window"] == "inside"]
        views = len({(r["sequence"], r["camera"]) for r in inside})
        cells = [mean([r["mae_px"] for r in inside if r["method"] == m]) for m in methods]
        modality = inside[0]["modality"] if inside else "–"
        out.append(f"| {condition} | {modality} | {views} | " + " | ".join(cells) + " |")
    out.append("")

    kinds = (("SOT", lambda r: r["persons"] == 1, (("mae_px", "MAE px", mean), ("acc", "ACC %", mean))),
             ("MOT", lambda r: r["persons"] > 1,
              (("mae_px", "MAE px", mean), ("mota", "MOTA", mean), ("ids", "IDS", _sum))))
    for condition in sorted(dict.fromkeys(r["condition"] for r in rows)):
        of_condition = [r for r in rows if r["condition"] == condition]
        for kind, keep, metrics in kinds:
            sel = [r for r in of_condition if keep(r)]
            if not sel:
                continue
            views = len({(r["sequence"], r["camera"]) for r in sel})
            head = [f"{label} {w}" for _, label, _ in metrics for w in ("in", "out")]
            out += [f"### {condition} ({sel[0]['modality']}), {kind}: {views} views", "",
                    "| method | " + " | ".join(head) + " | instances in |", "|---|" + "---|" * (len(head) + 1)]
            for m in methods:
                cells = []
                for key, _, reduce in metrics:
                    for window in WINDOWS:
                        cells.append(reduce([r[key] for r in sel if r["method"] == m and r["window"] == window]))
                instances = sum(r["instances"] for r in sel if r["method"] == m and r["window"] == "inside")
                out.append(f"| {m} | " + " | ".join(cells) + f" | {instances} |")
            out.append("")
    return "\n".join(out)


def _sum(values: list) -> str:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return str(int(sum(v))) if v else "–"
