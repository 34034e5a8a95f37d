"""Exact ground truth of a scene: 3D mouth, its pixel in each camera, face boxes, visibility, speaking.

- mouth3d: the mouth point on the head ellipsoid's surface (body.mouth), world metres.
- mouth2d: `Camera.project(mouth3d)` (lens distortion included), 0-based pixels; in a frame where the
  camera shakes, where the turned camera sees it (the calibration stays nominal, as on a real rig).
- face_box: the tight box (x, y, w, h) around the head ellipsoid's image: the projection of its contour
  (where the camera's rays graze it), sampled finely enough to be exact to 0.01 px. Not clipped to the image.
- visible: the mouth is inside the image and the straight ray from the camera to it meets no other
  person's body, no furniture and no moving object (the person's own head does not count: a mouth on the far side of a
  turned head is still the tracking target, as in the corpus's annotations).
- speaking: 1 inside the person's talk spurts, else 0.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from avgeom import Camera
from stnet.data.sequence import GroundTruth

from .body import Body, body, mouth
from .effects import boxes_at, shake_rotation, turned_points
from .geometry import ray_box, ray_ellipsoid, silhouette
from .scene import FlatBox, Room, Scene

CONTOUR_POINTS = 256
"""Points on the head's contour whose projection gives the face box: the polygon they make reaches
cos(pi / 256) of the outline's extent, within 8e-5 of the box size (< 0.01 px for heads up to 120 px)."""


def ground_truth(scene: Scene, frames: Mapping[str, np.ndarray]) -> dict[str, dict[str, GroundTruth]]:
    """Ground truth per camera and person id. `frames` gives each camera's frame numbers (F,) int: frame
    n is at n / fps seconds. Every quantity is computed once per instant, so cameras that share an
    instant get bit-identical 3D mouths. Pixels are where the camera sees the point, shake included."""
    numbers = np.unique(np.concatenate([np.asarray(f, dtype=np.int64) for f in frames.values()]))
    times = numbers / scene.fps
    bodies = {p.id: body(p, times, scene.room.floor_z) for p in scene.people}
    mouths = {pid: mouth(b) for pid, b in bodies.items()}
    out: dict[str, dict[str, GroundTruth]] = {}
    for cam, wanted in frames.items():
        camera = scene.rig.cameras[cam]
        turn = camera_turns(scene, cam, wanted)
        rows = np.searchsorted(numbers, wanted)
        out[cam] = {}
        for p in scene.people:
            b = Body(bodies[p.id].center[rows], bodies[p.id].axes[rows])
            m3 = mouths[p.id][rows]
            others = [Body(o.center[rows], o.axes[rows]) for pid, o in bodies.items() if pid != p.id]
            m2 = camera.project(m3 if turn is None else _turned(camera, turn, m3[:, None])[:, 0])
            inside = (m2[:, 0] >= -0.5) & (m2[:, 0] <= camera.width - 0.5) & (m2[:, 1] >= -0.5) \
                & (m2[:, 1] <= camera.height - 0.5)  # NaN (behind the camera) compares False
            out[cam][p.id] = GroundTruth(
                mouth3d=m3,
                mouth2d=m2,
                face_box=face_boxes(camera, b.center[:, 0], b.axes[:, 0], turn),
                visible=inside & ~occluded(camera, m3, others, scene.room, [boxes_at(scene, t) for t in times[rows]]),
                speaking=p.speech.active(times[rows]).astype(float),
            )
    return out


def camera_turns(scene: Scene, cam: str, numbers: np.ndarray) -> np.ndarray | None:
    """Each frame's camera shake (F, 3, 3) as `effects.shake_rotation` (identity when still), or None
    when the camera never shakes in these frames."""
    index = list(scene.rig.cameras).index(cam)
    shakes = [shake_rotation(scene, index, int(n)) for n in numbers]
    if all(s is None for s in shakes):
        return None
    return np.stack([np.eye(3) if s is None else s for s in shakes])


def _turned(camera: Camera, turn: np.ndarray | None, points: np.ndarray) -> np.ndarray:
    """Points (F, n, 3) of each frame moved by that frame's shake (`effects.turned_points`)."""
    if turn is None:
        return points
    return np.stack([turned_points(camera, t, p) for t, p in zip(turn, points)])


def face_boxes(camera: Camera, center: np.ndarray, axes: np.ndarray, turn: np.ndarray | None = None) -> np.ndarray:
    """Tight image boxes (F, 4) x, y, w, h of head ellipsoids (`center` (F, 3), `axes` (F, 3, 3)), seen
    by the camera turned by `turn` (F, 3, 3) per frame if given; NaN where part of the head cannot be
    projected (behind the camera or outside the lens' range)."""
    origin = camera.center.detach().numpy()
    outline = silhouette(origin, center, axes, CONTOUR_POINTS)  # (F, n, 3)
    uv = camera.project(np.nan_to_num(_turned(camera, turn, outline), nan=0.0))
    uv[np.isnan(outline).any(-1)] = np.nan
    lo, hi = uv.min(axis=1), uv.max(axis=1)  # NaN propagates: an unprojectable contour gives no box
    return np.concatenate([lo, hi - lo], axis=1)


def occluded(camera: Camera, points: np.ndarray, others: list[Body], room: Room,
             moving: Sequence[Sequence[FlatBox]] = ()) -> np.ndarray:
    """True where the segment from the camera to `points` (F, 3) passes through one of the `others`'
    body parts (at the same instant, row by row), through a piece of furniture, or through one of the
    moving boxes of that row (`moving`: per row, the boxes then)."""
    origin = camera.center.detach().numpy()
    rays = points - origin  # the point is at s = 1
    blocked = np.zeros(len(points), dtype=bool)
    for b in others:
        blocked |= (ray_ellipsoid(origin, rays[:, None], b.center, b.axes) < 1.0 - 1e-9).any(axis=1)
    for box in room.boxes:
        blocked |= ray_box(origin, rays, box.center, box.rotation, box.half)[0] < 1.0 - 1e-9
    for k, boxes in enumerate(moving):
        for box in boxes:
            blocked[k] |= bool(ray_box(origin, rays[k], box.center, box.rotation, box.half)[0] < 1.0 - 1e-9)
    return blocked
