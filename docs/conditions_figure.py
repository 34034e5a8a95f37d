"""Draw `docs/simulation-conditions.png`: one frame of each vision condition of `av16.3-sim:robust`.

    python docs/conditions_figure.py [--out docs/simulation-conditions.png]

Each tile is a frame of the condition's test scene in the middle of its labelled ("on") frames where
the target's face is well inside the image (for `out-of-view`: the last frame before the target
leaves; for `look-alike`: both visible), on the first camera that has one, rendered exactly as
`stnet simulate` renders it (mouths closed: the figure needs no audio), with the ground-truth face
box drawn in green.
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


def tile(scenario: str, seed: int, duration: float, condition: str | None, scale: float) -> np.ndarray:
    scene = make_scene(scenario, seed, duration, conditions=[condition] if condition else None)
    n = round(duration * scene.fps)
    frames = {c: np.arange(n) for c in scene.rig.cameras}
    truth = ground_truth(scene, frames)
    labels = condition_labels(scene, frames, truth)
    target = scene.effects.target
    cam, k = None, None
    for cam in scene.rig.cameras:
        box = truth[cam][target].face_box
        centre = box[:, :2] + box[:, 2:] / 2
        shown = np.isfinite(centre).all(1) & (centre[:, 0] > 20) & (centre[:, 0] < 340) & (centre[:, 1] > 20) \
            & (centre[:, 1] < 268)
        if condition == "out-of-view":  # the last frame before the target leaves this view
            on = labels.mask(cam, condition, target, n, ("on",))
            first = np.flatnonzero(on & (np.arange(n) > n // 3))
            pick = np.flatnonzero(shown[:first[0]]) if len(first) else []
        elif condition == "look-alike":
            pick = np.flatnonzero(labels.mask(cam, condition, target, n, ("on",)) & truth[cam]["person1"].visible
                                  & truth[cam]["person2"].visible)
        else:
            on = labels.mask(cam, condition, target, n, ("on",)) if condition else np.ones(n, bool)
            pick = np.flatnonzero(on & shown)
        if len(pick):
            k = int(pick[-1] if condition == "out-of-view" else pick[len(pick) // 2])
            break
    job = VideoJob.build(scene, [cam], np.zeros((len(scene.people), n)), 0.02)
    image = np.ascontiguousarray(job.frames(cam, [k])[0][..., ::-1])  # BGR for OpenCV
    x, y, w, h = truth[cam][target].face_box[k]
    if np.isfinite([x, y, w, h]).all():
        cv2.rectangle(image, (round(x), round(y)), (round(x + w), round(y + h)), (60, 220, 60), 1)
    image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    image[:18] = image[:18] // 3
    text = f"{condition or 'no condition'}: {cam} frame {k}"
    cv2.putText(image, text, (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return image


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("simulation-conditions.png"))
    parser.add_argument("--scale", type=float, default=0.6, help="tile size relative to the camera's (default 0.6)")
    args = parser.parse_args()
    specs = {s.conditions[0]: s for s in ROBUST_TEST if len(s.conditions) == 1}
    vision = [name for name, c in CONDITIONS.items() if c.modality == "vision"]
    first = specs[vision[0]]
    tiles = [tile(first.scenario, first.seed, first.duration, None, args.scale)]
    tiles += [tile(specs[n].scenario, specs[n].seed, specs[n].duration, n, args.scale) for n in vision]
    while len(tiles) % 3:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.concatenate(tiles[i:i + 3], axis=1) for i in range(0, len(tiles), 3)]
    cv2.imwrite(str(args.out), np.concatenate(rows, axis=0))
    print(args.out)


if __name__ == "__main__":
    main()
