"""Does each simulator condition break the modality it targets? `python -m benchmarks.sim_hardness`

For each condition, one scene of it (the `av16.3-sim:robust` test scene of that condition unless
--seed-offset moves the seed) is simulated (cached under --out), and the baseline of the modality runs
on every camera: OpenCV's CSRT for vision conditions, the audio-only stGCF peak (`ao`) for audio ones.
The error on the target (person1) in every frame with ground truth is pooled inside its labelled frames
(phases "on" and "after") and outside every label of that modality (`reverb` labels the frames where the
target faces away from the arrays). In a preset's scene (`meeting`) each of its conditions is
measured inside its own labels against the frames without labels of its modality. Targets (issue):
CSRT's MAE inside >= 3x outside or its ACC 30 points lower; the stGCF's MAE inside >= 2x outside.
Prints a table; --json writes the rows.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from stnet.data import read_av163_sequence
from stnet.evaluate import estimates, ground_truth, run_method
from stnet.sim import read_conditions, simulate
from stnet.sim.conditions import CONDITIONS, condition_names
from stnet.sim.splits import ROBUST_TEST, scene_name

TARGET = "person1"
"""The person every condition aims at (`Effects.target`); bystanders and twins the conditions add are
tracked by the baselines but not scored here."""


SPEAKING_ONLY = False
"""With --speaking: score audio conditions only on frames where the target speaks."""


def errors(sequence, cam: str, method: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Persons, per-(frame, person) 2D errors (F, K) px (NaN without ground truth) and half face-box
    diagonals (F, K) of `method` on (sequence, cam); with SPEAKING_ONLY, audio methods' frames where the
    person is silent count as without ground truth."""
    truth = ground_truth(sequence, cam)
    uv, _ = estimates(run_method(method, None, sequence, cam), truth.persons, len(truth.uv))
    half = truth.diagonal / 2
    if SPEAKING_ONLY and method == "ao":
        flags = sequence.truth(cam)
        speaking = np.stack([flags[p].speaking > 0 for p in truth.persons], 1)
        half = np.where(speaking, half, np.nan)
    return truth.persons, np.linalg.norm(uv - truth.uv, axis=-1), half


def pooled(err: np.ndarray, half: np.ndarray, mask: np.ndarray) -> tuple[float, float, int]:
    """MAE (px), ACC (%) and count over the (frame, person) pairs of `mask` that have ground truth."""
    has = mask & np.isfinite(half)
    if not has.any():
        return math.nan, math.nan, 0
    e = err[has]
    ok = np.where(np.isfinite(e), e <= half[has], False)
    return float(np.nanmean(e)), 100.0 * float(ok.mean()), int(has.sum())


def measure(name: str, scenario: str, seed: int, duration: float, out: Path, cameras: list[str] | None = None,
            scene: str | None = None) -> dict:
    """The row of condition `name` in the scene of `scene` (a condition or preset; default `name`)."""
    condition = CONDITIONS[name]
    method = "csrt" if condition.modality == "vision" else "ao"
    folder = out / f"{scene_name(scenario, seed)}-{scene or name}"
    if not folder.is_dir():
        simulate(scenario, seed, out, duration, name=folder.name, conditions=[scene or name], progress=False,
                 cameras=cameras)
    labels = read_conditions(folder)
    seq = read_av163_sequence(folder)
    inside, outside = ([], [], []), ([], [], [])
    for cam in seq.cameras:
        persons, err, half = errors(seq, cam, method)
        keep = [persons.index(TARGET)]  # the person the conditions aim at (visitors they add are not scored)
        persons, err, half = [TARGET], err[:, keep], half[:, keep]
        f = len(err)
        mine = np.stack([labels.mask(cam, name, p, f) for p in persons], 1)
        other = np.stack([labels.any_mask(cam, p, f, condition.modality) for p in persons], 1)
        for bucket, mask in ((inside, mine), (outside, ~other)):
            bucket[0].append(err[mask])
            bucket[1].append(half[mask])
    where = f"{scenario}/{seed}" + (f" {scene}" if scene else "")
    row = {"condition": name, "modality": condition.modality, "scene": where, "method": method}
    for key, (e, h, _) in (("in", inside), ("out", outside)):
        e, h = np.concatenate(e), np.concatenate(h)
        row[f"mae_{key}_px"], row[f"acc_{key}"], row[f"n_{key}"] = pooled(e, h, np.ones(e.shape, bool))
    row["mae_ratio"] = row["mae_in_px"] / row["mae_out_px"]
    row["acc_drop"] = row["acc_out"] - row["acc_in"]
    target = 3.0 if method == "csrt" else 2.0
    row["met"] = bool(row["mae_ratio"] >= target or (method == "csrt" and row["acc_drop"] >= 30))
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("data/hardness"), help="scene cache (default data/hardness)")
    parser.add_argument("--conditions", help="comma-separated subset (default: all)")
    parser.add_argument("--cameras", help="comma-separated cameras to simulate (default: all; a quick check)")
    parser.add_argument("--scenario", help="use this scenario instead of each condition's test scenario")
    parser.add_argument("--seed-offset", type=int, default=0, help="add this to each scene's seed")
    parser.add_argument("--speaking", action="store_true",
                        help="score audio conditions only where the target speaks (not for target-silent)")
    parser.add_argument("--json", type=Path, help="also write the rows to this file")
    args = parser.parse_args()
    wanted = args.conditions.split(",") if args.conditions else list(CONDITIONS)
    global SPEAKING_ONLY
    SPEAKING_ONLY = args.speaking
    rows = []
    print(f"{'condition':18s}{'scene':24s}{'method':7s}{'MAE in':>8s}{'MAE out':>8s}{'ratio':>7s}"
          f"{'ACC in':>8s}{'ACC out':>8s}{'n in':>7s}{'n out':>7s}  met")
    jobs = []
    for scenario, seed, duration, conditions in ROBUST_TEST:
        (label,) = conditions
        if label in CONDITIONS:  # one condition; a preset: each of its conditions that has an outside
            jobs += [(label, scenario, seed, duration, None)] if label in wanted else []
        elif label in wanted or not args.conditions:
            jobs += [(c, scenario, seed, duration, label) for c in condition_names(label)]
    for name, scenario, seed, duration, scene in jobs:
        start = time.perf_counter()
        r = measure(name, args.scenario or scenario, seed + args.seed_offset, duration, args.out,
                    args.cameras.split(",") if args.cameras else None, scene)
        rows.append(r)
        print(f"{r['condition']:18s}{r['scene']:24s}{r['method']:7s}{r['mae_in_px']:8.1f}{r['mae_out_px']:8.1f}"
              f"{r['mae_ratio']:7.1f}{r['acc_in']:8.1f}{r['acc_out']:8.1f}{r['n_in']:7d}{r['n_out']:7d}  "
              f"{'yes' if r['met'] else 'NO'}  ({time.perf_counter() - start:.0f} s)", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0 if all(r["met"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
