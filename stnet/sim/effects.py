"""What a scene's conditions (`Scene.effects`) do at one instant or frame: the light level, each
camera's shake and motion blur, the moving objects. The renderer, the ground truth and the labels all
read them from here, so a frame and its labels always agree.

Per-frame draws (shake, blur direction) come from `default_rng([seed, stream, camera index, frame])`,
so they do not depend on how frames are split among workers.
"""

from __future__ import annotations

import cv2
import numpy as np

from avgeom import Camera

from .scene import FlatBox, Scene, window_value

SHAKE_STREAM, BLUR_STREAM = 5, 6
"""Random streams of the per-frame shake and blur draws (the pipeline's are 1-3)."""


def light_level(scene: Scene, t: np.ndarray | float) -> np.ndarray:
    """The lighting at times `t` (...) s as a fraction of normal (1 without a light condition)."""
    return window_value(scene.effects.light, t, 1.0)


def shake_rotation(scene: Scene, cam_index: int, frame: int) -> np.ndarray | None:
    """The rotation (3, 3) of camera `cam_index`'s own frame at frame number `frame` (x_cam' = S x_cam),
    or None when the camera is still. Its rotation vector is Gaussian with the window's RMS angle."""
    angle = float(window_value(scene.effects.shake, frame / scene.fps, 0.0))
    if angle == 0:
        return None
    rng = np.random.default_rng([scene.seed, SHAKE_STREAM, cam_index, int(frame)])
    rotvec = angle / np.sqrt(3.0) * rng.standard_normal(3)
    return cv2.Rodrigues(rotvec)[0]


def camera_blur(scene: Scene, cam_index: int, frame: int) -> np.ndarray | None:
    """The camera's own motion during the exposure of frame `frame`: the blur vector (du, dv) px (length
    the window's, direction drawn per frame), or None outside blur windows."""
    length = float(window_value(scene.effects.blur, frame / scene.fps, 0.0))
    if length == 0:
        return None
    rng = np.random.default_rng([scene.seed, BLUR_STREAM, cam_index, int(frame)])
    angle = rng.uniform(0, 2 * np.pi)
    return length * np.array([np.cos(angle), np.sin(angle)])


def boxes_at(scene: Scene, t: float) -> list[FlatBox]:
    """The moving objects at time `t` (s)."""
    return [box.at(t) for box in scene.effects.occluders if box.span[0] <= t < box.span[1]]


def turned_points(camera: Camera, shake: np.ndarray | None, points: np.ndarray) -> np.ndarray:
    """World points (..., 3) moved so that the nominal `camera` sees them where the camera turned by
    `shake` (3, 3) (or None: not turned) sees the originals: C + R^T S R (X - C)."""
    if shake is None:
        return points
    rotation = camera.extrinsic[:, :3].detach().numpy()
    centre = camera.center.detach().numpy()
    return centre + (points - centre) @ (rotation.T @ shake @ rotation).T
