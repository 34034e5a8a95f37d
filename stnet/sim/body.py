"""A person's body at given times: joints from the pose tracks, then one ellipsoid per body part.

An ellipsoid is a centre c (3,) and a matrix A (3, 3) whose columns are its semi-axis vectors: the unit
sphere's point u maps to c + A u. Column order is (forward, left, along): for the head (face direction,
left ear, crown); for a limb (forward-ish, lateral, along the bone), so textures read u directly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .motion import smoothstep
from .scene import STRIDE, Person

PARTS = (
    "head", "neck", "torso", "hips",
    "upper_arm_l", "upper_arm_r", "forearm_l", "forearm_r", "hand_l", "hand_r",
    "thigh_l", "thigh_r", "shin_l", "shin_r", "shoe_l", "shoe_r",
)
"""Body parts, in the order of `Body.center` / `Body.axes`; the head is first."""

SEAT_HEIGHT = 0.47
"""Pelvis height above the floor when seated, metres."""

MOUTH_ELEVATION = -0.42
"""Elevation (radians) of the mouth on the head ellipsoid, seen from its centre, in the face direction."""

HEAD_RADII = np.array([0.100, 0.078, 0.115])
"""Head ellipsoid semi-axes (front-back, side, up) for a 1.75 m person, metres."""


@dataclass(frozen=True)
class Body:
    """Ellipsoids of every part at T times: `center` (T, P, 3), `axes` (T, P, 3, 3); P = len(PARTS)."""

    center: np.ndarray
    axes: np.ndarray


def body(person: Person, t: np.ndarray, floor_z: float) -> Body:
    """The body of `person` at times `t` (T,) seconds, for a room whose floor is at `floor_z`."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    H = person.height
    k = H / 1.75
    s = np.clip(person.posture(t)[:, 0], 0.0, 1.0)
    upright = smoothstep((s - 0.8) / 0.2)  # gait and heading-from-motion only when standing
    velocity = person.position.velocity(t)
    speed = np.linalg.norm(velocity, axis=-1)
    f, lat = _heading(person, t, velocity, speed, upright)
    z = np.array([0.0, 0.0, 1.0])
    walk = smoothstep(speed / 0.5) * upright
    phase = 2 * np.pi * person.walked(t) / STRIDE

    lean = _lerp(0.15, 0.02, s)
    spine = np.cos(lean)[:, None] * z + np.sin(lean)[:, None] * f
    hip_h = _lerp(SEAT_HEIGHT, 0.53 * H, s) + 0.012 * walk * np.cos(2 * phase)
    pelvis = np.concatenate([person.position(t), (floor_z + hip_h)[:, None]], axis=1)
    shoulder = pelvis + 0.30 * H * spine
    head, head_axes = _head(person, t, f, shoulder, spine, lean, k)

    parts = {
        "head": (head, head_axes),
        "neck": _segment(shoulder - 0.02 * z, head - 0.06 * spine, 0.05 * k, lat),
        "torso": _ellipsoid(0.5 * (pelvis + shoulder), np.cos(lean)[:, None] * f - np.sin(lean)[:, None] * z,
                            lat, spine, (0.12 * k, 0.19 * k, 0.15 * H + 0.04)),
        "hips": _ellipsoid(pelvis, f, lat, z, (0.12 * k, 0.17 * k, 0.11 * k)),
    }
    gait = walk * np.sin(phase)  # > 0: the left leg swings forward, the left arm back
    for side, sign in (("l", 1.0), ("r", -1.0)):
        arm = _limb(shoulder - 0.04 * z + sign * 0.18 * k * lat, f, z,
                    _lerp(0.75, -sign * 0.35 * gait, s), _lerp(1.62, -sign * 0.35 * gait + 0.25 + 0.2 * walk, s),
                    (0.17 * H, 0.15 * H))
        parts[f"upper_arm_{side}"] = _segment(arm[0], arm[1], 0.048 * k, lat)
        parts[f"forearm_{side}"] = _segment(arm[1], arm[2], 0.040 * k, lat)
        parts[f"hand_{side}"] = _ellipsoid(arm[2] + 0.04 * _unit(arm[2] - arm[1]), f, lat, z, (0.045 * k,) * 3)
        knee = 0.5 * walk * np.maximum(0.0, -sign * np.cos(phase))
        leg = _limb(pelvis + sign * 0.09 * k * lat, f, z,
                    _lerp(np.pi / 2, sign * 0.4 * gait, s), _lerp(0.1, sign * 0.4 * gait - knee, s),
                    (0.245 * H, 0.25 * H))
        parts[f"thigh_{side}"] = _segment(leg[0], leg[1], 0.075 * k, lat)
        parts[f"shin_{side}"] = _segment(leg[1], leg[2], 0.055 * k, lat)
        parts[f"shoe_{side}"] = _ellipsoid(leg[2] + 0.05 * k * f, f, lat, z, (0.13 * k, 0.05 * k, 0.04 * k))
    return Body(np.stack([parts[p][0] for p in PARTS], axis=1), np.stack([parts[p][1] for p in PARTS], axis=1))


def mouth(b: Body) -> np.ndarray:
    """The 3D mouth of a body at each of its T times: on the head's surface in the face direction, (T, 3) m."""
    u = np.array([np.cos(MOUTH_ELEVATION), 0.0, np.sin(MOUTH_ELEVATION)])
    return b.center[:, 0] + b.axes[:, 0] @ u


def face_direction(b: Body) -> np.ndarray:
    """The unit direction the face points at each of the body's T times (the head's forward axis), (T, 3)."""
    forward = b.axes[:, 0, :, 0]
    return forward / np.linalg.norm(forward, axis=-1, keepdims=True)


def _heading(person: Person, t: np.ndarray, v: np.ndarray, speed: np.ndarray,
             upright: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward and left unit vectors (T, 3): the yaw track, turned towards the walking direction `v`
    (T, 2) m/s of `speed` (T,) as far as the person is `upright` (T,) in [0, 1] (one sitting down may
    move backwards)."""
    yaw = person.yaw(t)[:, 0]
    w = (smoothstep((speed - 0.1) / 0.3) * upright)[:, None]
    d = (1 - w) * np.stack([np.cos(yaw), np.sin(yaw)], -1) + w * v / np.maximum(speed, 1e-9)[:, None]
    d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)
    zeros = np.zeros(len(t))
    return np.stack([d[:, 0], d[:, 1], zeros], -1), np.stack([-d[:, 1], d[:, 0], zeros], -1)


def _head(person: Person, t: np.ndarray, f: np.ndarray, shoulder: np.ndarray, spine: np.ndarray,
          lean: np.ndarray, k: float) -> tuple[np.ndarray, np.ndarray]:
    """Head centre (T, 3) and axes (T, 3, 3): the body's heading `f` (T, 3) plus the head turn, pitched by
    the nod and half the lean."""
    yaw = np.arctan2(f[:, 1], f[:, 0]) + person.head_yaw(t)[:, 0]
    pitch = person.head_pitch(t)[:, 0] + 0.5 * lean
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    forward = np.stack([cy * cp, sy * cp, -sp], -1)
    left = np.stack([-sy, cy, np.zeros_like(cy)], -1)
    up = np.cross(forward, left)
    radii = HEAD_RADII * k**0.3
    centre = shoulder + 0.20 * k * spine + 0.02 * forward
    return centre, np.stack([forward * radii[0], left * radii[1], up * radii[2]], axis=-1)


def _limb(root: np.ndarray, f: np.ndarray, z: np.ndarray, a1: np.ndarray, a2: np.ndarray,
          lengths: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two bones from `root` (T, 3) in the sagittal plane, at angles a1, a2 (T,) radians from straight
    down towards forward: returns root, middle joint and end (T, 3)."""
    mid = root + lengths[0] * _direction(a1, f, z)
    return root, mid, mid + lengths[1] * _direction(a2, f, z)


def _direction(angle: np.ndarray, f: np.ndarray, z: np.ndarray) -> np.ndarray:
    return np.sin(angle)[:, None] * f - np.cos(angle)[:, None] * z


def _segment(a: np.ndarray, b: np.ndarray, radius: float, lat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A bone from a to b (T, 3) as an ellipsoid of `radius` that reaches just past both joints."""
    d = b - a
    length = np.linalg.norm(d, axis=-1, keepdims=True)
    along = d / np.maximum(length, 1e-9)
    side = _unit(lat - np.sum(lat * along, -1, keepdims=True) * along)
    fwd = np.cross(side, along)
    return 0.5 * (a + b), np.stack([fwd * radius, side * radius, along * (0.5 * length + 0.5 * radius)], axis=-1)


def _ellipsoid(centre: np.ndarray, e1: np.ndarray, e2: np.ndarray, e3: np.ndarray,
               radii: tuple) -> tuple[np.ndarray, np.ndarray]:
    r = [np.asarray(x, dtype=float) for x in radii]
    axes = np.stack([np.broadcast_to(e, centre.shape) * ri for e, ri in zip((e1, e2, e3), r)], axis=-1)
    return centre, axes


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _lerp(a: float | np.ndarray, b: float | np.ndarray, s: np.ndarray) -> np.ndarray:
    return (1 - s) * a + s * b
