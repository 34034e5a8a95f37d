"""Draw `docs/simulation-conditions.png`: one frame of each vision condition of `av16.3-sim:robust`.

    python docs/conditions_figure.py [--out docs/simulation-conditions.png]

Each tile is the frame in the middle of the condition's first labelled run ("on") of its test scene,
on the first camera that has one, rendered exactly as `stnet simulate` renders it (mouths closed: the
figure needs no audio), with the ground-truth face box drawn in green.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from stnet.sim import make_scene
from stnet.sim.conditions import CONDITIONS, condition_labels
from stnet.sim.pipeline import VideoJob
from stnet.sim.splits import ROBUST_TEST
from stnet.sim.truth import ground_truth


def tile(scenario: str, seed: int, duration: float, condition: str | None) -> np.ndarray:
    scene = make_scene(scenario, seed, duration, conditions=[condition] if condition else None)
    n = round(duration * scene.fps)
    frames = {c: np.arange(n) for c in scene.rig.cameras}
    truth = ground_truth(scene, frames)
    labels = condition_labels(scene, frames, truth)
    cam, k = "cam1", n // 2
    if condition:
        for cam in scene.rig.cameras:
            on = labels.mask(cam, condition, scene.effects.target, n, ("on",))
            if on.any():
                edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
                k = int((edges[0] + edges[1] - 1) // 2)
                break
    job = VideoJob.build(scene, [cam], np.zeros((len(scene.people), n)), 0.02)
    image = np.ascontiguousarray(job.frames(cam, [k])[0][..., ::-1])  # BGR for OpenCV
    x, y, w, h = truth[cam][scene.effects.target].face_box[k]
    if np.isfinite([x, y, w, h]).all():
        cv2.rectangle(image, (round(x), round(y)), (round(x + w), round(y + h)), (60, 220, 60), 1)
    text = f"{condition or 'no condition'}  {cam} frame {k}"
    cv2.putText(image, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(image, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return image


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("simulation-conditions.png"))
    args = parser.parse_args()
    specs = {s.conditions[0]: s for s in ROBUST_TEST if len(s.conditions) == 1}
    vision = [name for name, c in CONDITIONS.items() if c.modality == "vision"]
    first = specs[vision[0]]
    tiles = [tile(first.scenario, first.seed, first.duration, None)]
    tiles += [tile(specs[n].scenario, specs[n].seed, specs[n].duration, n) for n in vision]
    while len(tiles) % 3:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.concatenate(tiles[i:i + 3], axis=1) for i in range(0, len(tiles), 3)]
    cv2.imwrite(str(args.out), np.concatenate(rows, axis=0))
    print(args.out)


if __name__ == "__main__":
    main()
