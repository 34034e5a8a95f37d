"""Conditions: scenario options under which vision or audio fails, and their exact per-frame labels.

A condition changes a scene (`apply(scene, rng) -> scene`: dims the light, dresses two people alike,
adds a person or an object in front of a camera, a loudspeaker, ...) and says which frames it affects
(`on(view) -> {person: (F,) bool}` for one camera). Conditions compose: they are applied in the order
of CONDITIONS, each with its own generator `default_rng([seed, CONDITION_STREAM, k])` (k its place in
CONDITIONS), so adding one never changes the draws of another, and a scene without conditions is the
scenario's own, byte for byte.

Most conditions act in one window in the second half of the scene (after a clean stretch, so that a
tracker has something to lose); the light, shake, blur and board windows fall where the target moves
(a tracker blind to a still target loses nothing); the look-alike's long visit starts after the first
quarter; `reverb` holds throughout the scene and labels the frames where a talker faces away from the
arrays. Window sizes are module constants below.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from avgeom import Camera
from stnet.data.sequence import GroundTruth

from .activity import SILENT, SpeechActivity, merged
from .body import Body, body, face_direction, mouth
from .effects import light_level
from .geometry import ray_box, ray_ellipsoid
from .labels import ConditionLabels, labels_from_rows
from .motion import Trajectory
from .scene import Interferer, MovingBox, OrientedBox, Person, Scene, in_windows
from .sounds import KINDS
from .staging import FACING_CAMERAS, TABLE_HALF, WAYPOINTS, Itinerary, make_person, random_looks, table_point

CONDITION_STREAM = 4
"""Random stream of the conditions' scene changes: default_rng([seed, CONDITION_STREAM, k])."""

RECOVERY_S = 2.0
"""Seconds after a vision condition ends that are labelled phase "after" (a tracker must re-acquire)."""

DIM_LEVEL, OFF_LEVEL = 0.06, 0.01
"""`dark`: the light dims to 6 % for DIM_S, then is switched off (1 % stays: daylight under the door)."""
DIM_S = 0.8

SHAKE_RMS = np.radians(1.5)
"""`shake`: RMS rotation of the per-frame camera jitter, radians (1.5 deg, about 10 px at AV16.3's focal length)."""

BLUR_PX = (25.0, 40.0)
"""`blur`: range of the camera's motion-blur length, pixels."""

COVERED = 0.9
"""`occlusion-*`: a head counts as hidden when at least this share of its camera-facing surface is."""

HEAD_SAMPLES = 96
"""Points on the head ellipsoid tested for coverage (those facing the camera count)."""

INTERFERER_DB = 10.0
"""`interferer`: level above a talker's speech (both at 1 m)."""

NOISE_SNR_DB = -5.0
"""`noise`: speech-to-diffuse-noise ratio at the microphones, dB."""

REVERB_RT60 = 1.0
"""`reverb`: reverberation time, seconds."""

MOUTH_DIRECTIVITY = 0.6
"""`reverb`: the mouths' cardioid-family pattern p (g = p + (1 - p) cos theta: 4.4 dB down at the side,
14 dB behind; `stnet.sim.audio` says why)."""

AWAY_GAIN = 0.5
"""`reverb`: a talker counts as facing away from the arrays when the mouth pattern's gain towards the
microphones' centroid is at most this (6 dB below the front): cos theta <= -0.25 for p = 0.6."""

LOOKALIKE_HOLD_S = (1.2, 1.6)
"""`look-alike`: range of the time the twin stands on the line from the target to each camera, seconds."""

LOOKALIKE_FRONT = 0.3
"""`look-alike`: how much nearer each camera than the target the twin stands on its line, metres."""

LOOKALIKE_CLOSE = 1.5
"""`look-alike`: two look-alikes are close when their face-box centres are within this many face-box
diagonals (the larger of the two)."""


@dataclass(frozen=True)
class View:
    """What a label function sees of one camera: the scene, the camera's name and index, its frame
    numbers (F,) and times (F,) s, each person's ground truth and body at those frames."""

    scene: Scene
    cam: str
    cam_index: int
    numbers: np.ndarray
    times: np.ndarray
    truth: Mapping[str, GroundTruth]
    bodies: Mapping[str, Body]

    @property
    def camera(self) -> Camera:
        return self.scene.rig.cameras[self.cam]

    def everyone(self, mask: np.ndarray) -> dict[str, np.ndarray]:
        return {p.id: mask for p in self.scene.people}


@dataclass(frozen=True)
class Condition:
    """A named condition: the modality it breaks, a one-line summary, how it changes a scene, and
    which frames of a camera it affects."""

    name: str
    modality: str
    summary: str
    apply: Callable[[Scene, np.random.Generator], Scene]
    on: Callable[[View], dict[str, np.ndarray]]


# --- helpers ---------------------------------------------------------------------------------------------


def _late(rng: np.random.Generator, duration: float, length: float) -> float:
    """A window start in the scene's second half, ending 1 s before its end where there is room."""
    lo = max(1.0, 0.45 * duration)
    return float(rng.uniform(lo, max(lo, duration - length - 1.0)))


def _busy(scene: Scene, rng: np.random.Generator, length: float) -> float:
    """A window start in the second half (as `_late`) where the target moves: among the starts on a
    0.2 s grid, one whose head path over the window is in the longest third (a tracker that loses
    sight of a still target loses nothing)."""
    starts = _late_starts(scene, length, 1.0)
    if len(starts) < 3:
        return _late(rng, scene.duration, length)
    t = starts[:, None] + np.linspace(0.0, length, 12)
    head = body(_target(scene), t.ravel(), scene.room.floor_z).center[:, 0].reshape(len(starts), 12, 3)
    path = np.linalg.norm(np.diff(head, axis=1), axis=-1).sum(axis=1)
    return float(rng.choice(starts[path >= np.quantile(path, 2 / 3)]))


def _late_starts(scene: Scene, length: float, end: float) -> np.ndarray:
    """Window starts on a 0.2 s grid in the second half of the scene (from 45 %, at least 1 s in) for a
    window of `length` s that ends at least `end` s before the scene does (at least one start)."""
    lo = max(1.0, 0.45 * scene.duration)
    return np.arange(lo, max(lo, scene.duration - length - end) + 1e-9, 0.2)


def _with(scene: Scene, **changes) -> Scene:
    return dataclasses.replace(scene, effects=dataclasses.replace(scene.effects, **changes))


def _target(scene: Scene) -> Person:
    return next(p for p in scene.people if p.id == scene.effects.target)


def _replace_person(scene: Scene, person: Person) -> Scene:
    return dataclasses.replace(scene, people=tuple(person if p.id == person.id else p for p in scene.people))


def _need_people(scene: Scene, n: int, name: str) -> None:
    if len(scene.people) < n:
        raise ValueError(f"condition {name!r}: needs at least {n} people, scenario {scene.scenario!r} has "
                         f"{len(scene.people)}")


def _shift(scene: Scene) -> np.ndarray:
    return scene.rig.mics.positions[:, :2].mean(0).numpy()


# --- vision ------------------------------------------------------------------------------------------------


def _dark(scene: Scene, rng: np.random.Generator) -> Scene:
    off = rng.uniform(1.0, 3.0)
    start = _busy(scene, rng, DIM_S + off)
    dim, off = (start, start + DIM_S, DIM_LEVEL), (start + DIM_S, start + DIM_S + off, OFF_LEVEL)
    return _with(scene, light=(*scene.effects.light, dim, off))


def _dark_on(view: View) -> dict[str, np.ndarray]:
    return view.everyone(light_level(view.scene, view.times) <= 0.1)


def _flicker(scene: Scene, rng: np.random.Generator) -> Scene:
    """Segments of 40-160 ms alternate between near darkness (2-8 %) and 50-100 % light for 2-3 s."""
    length = rng.uniform(2.0, 3.0)
    start = _busy(scene, rng, length)
    t, low, segments = start, True, []
    while t < start + length:
        d = min(rng.uniform(0.04, 0.16), start + length - t)
        segments.append((t, t + d, rng.uniform(0.02, 0.08) if low else rng.uniform(0.5, 1.0)))
        t, low = t + d, not low
    return _with(scene, light=scene.effects.light + tuple(segments), flicker=((start, start + length, 1.0),))


def _flicker_on(view: View) -> dict[str, np.ndarray]:
    return view.everyone(in_windows(view.scene.effects.flicker, view.times))


def _look_alike(scene: Scene, rng: np.random.Generator) -> Scene:
    """The target's twin (same clothing, hair, skin, eyes and height; silent) walks in from outside every
    view to 0.6 m beside the target, then steps in front of them onto the line to each camera in turn
    (LOOKALIKE_FRONT nearer the camera; the cameras in the order of their direction, so the twin crosses
    in front of the target), stays LOOKALIKE_HOLD_S on each line while the target talks on, and walks
    out of every view again. The target keeps still from a quarter of the scene until then."""
    target = _target(scene)
    hold = rng.uniform(*LOOKALIKE_HOLD_S)
    start = scene.duration * 0.25  # the target keeps still from here
    now = body(target, np.array([start]), scene.room.floor_z)
    head_xy = now.center[0, 0, :2]
    head_offset = head_xy - target.position(start)
    ahead = np.zeros(2)
    lines = []
    for cam in scene.rig.cameras.values():
        towards = cam.center.detach().numpy()[:2] - head_xy
        lines.append(towards / np.linalg.norm(towards))
        ahead += lines[-1]
    spots = []
    for u in lines:  # the twin's head on the line from the target's head to the camera
        if _clear_of_table(scene, head_xy + LOOKALIKE_FRONT * u - head_offset):
            spots.append((float(np.arctan2(ahead[0] * u[1] - ahead[1] * u[0], ahead @ u)), u))
    if not spots:
        raise ValueError(f"condition 'look-alike': no room in front of {target.id} (the table is in the way)")
    spots = [u for _, u in sorted(spots, key=lambda s: s[0])]
    if rng.random() < 0.5:
        spots.reverse()
    line = [head_xy + LOOKALIKE_FRONT * u - head_offset for u in spots]
    side = line[0] - line[-1] if len(line) > 1 else np.array([-spots[0][1], spots[0][0]])
    side = side / np.linalg.norm(side)
    first = line[0] + 0.6 * side
    if not _clear_of_table(scene, first):
        first = line[0] - 0.6 * side
    speed = 0.6
    legs = [first, *line]
    visit = 0.4 + sum(max(float(np.linalg.norm(b - a)) / speed, 0.3) for a, b in itertools.pairwise(legs))
    visit += len(line) * hold
    latest = scene.duration - visit - 0.5
    if latest < start + 0.5:
        raise ValueError(f"condition 'look-alike': the twin's visit ({visit:.1f} s) does not fit after the "
                         f"first quarter of this {scene.duration:g} s scene")
    t0 = float(rng.uniform(start + 0.5, latest))
    away = line[-1] + 0.5 * spots[-1]  # a step towards the camera first, clear of the target
    twin = _visitor(scene, rng, first, t0, 0.0, via=[*((p, speed, hold) for p in line), (away, 1.0, 0.0)])
    twin = dataclasses.replace(twin, appearance=target.appearance, height=target.height)
    target = dataclasses.replace(target, position=_pinned(target.position, start, t0 + visit + 0.5))
    scene = _replace_person(scene, target)
    return _with(dataclasses.replace(scene, people=(*scene.people, twin)), look_alike=(target.id, twin.id))


def _pinned(track: Trajectory, t0: float, t1: float) -> Trajectory:
    """`track` holding its keyframed value at `t0` until `t1` (the sway goes on)."""
    hold = track(t0) - _sway(track, t0)
    before = [t for t in track.times if t < t0 - 1e-3]
    after = [t for t in track.times if t > t1 + 1e-3]
    values = [track(t) - _sway(track, t) for t in before] + [hold, hold] + [track(t) - _sway(track, t) for t in after]
    return Trajectory(np.array([*before, t0, t1, *after]), np.stack(values), track.sway_amp, track.sway_freq,
                      track.sway_phase)


def _clear_of_table(scene: Scene, floor_xy: np.ndarray) -> bool:
    """True when the floor point (2,) is at least 0.3 m outside the table."""
    return bool(np.any(np.abs(floor_xy - _shift(scene)) > np.array(TABLE_HALF) + 0.3))


def _visitor(scene: Scene, rng: np.random.Generator, spot: np.ndarray, t0: float, hold: float,
             via: Sequence[tuple[np.ndarray, float, float]] = ()) -> Person:
    """A silent person who walks from the exit (outside every view) to the floor point `spot` (2,),
    arriving 0.2 s before `t0`, stays `hold` + 0.4 s, then walks on through `via` (floor point (2,),
    speed m/s, stay s: facing the cameras there), and walks back out."""
    exit_ = table_point(_shift(scene), *WAYPOINTS["exit"])
    speed = 1.2
    walk = max(float(np.linalg.norm(spot - exit_)) / speed, 0.3)
    route = Itinerary(exit_, True, FACING_CAMERAS).pause(max(t0 - 0.2 - walk, 0.05))
    route.walk(spot, speed=speed).pause(hold + 0.4)
    for point, pace, stay in via:
        route.walk(point, speed=pace)
        if stay > 0:
            route.pause(stay, face=FACING_CAMERAS)
    route.walk(exit_, speed=speed)
    route.pause(max(scene.duration - route.t, 0.0) + 1.0)
    tops = {p.appearance.top for p in scene.people}
    look = next(look for look in random_looks(rng, 6) if look.top not in tops)
    return make_person(rng, len(scene.people), look, route, scene.duration, SILENT, 0.3)


def _look_alike_on(view: View) -> dict[str, np.ndarray]:
    a, b = view.scene.effects.look_alike
    centre = {p: view.truth[p].face_box[:, :2] + view.truth[p].face_box[:, 2:] / 2 for p in (a, b)}
    diagonal = np.maximum(*(np.hypot(view.truth[p].face_box[:, 2], view.truth[p].face_box[:, 3]) for p in (a, b)))
    inside = _in_image(view, a) & _in_image(view, b)
    close = inside & (np.linalg.norm(centre[a] - centre[b], axis=1) < LOOKALIKE_CLOSE * diagonal)
    return {a: close, b: close}


def _in_image(view: View, person: str) -> np.ndarray:
    uv = view.truth[person].mouth2d
    cam = view.camera
    return (uv[:, 0] >= -0.5) & (uv[:, 0] <= cam.width - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= cam.height - 0.5)


def _still_window(scene: Scene, person: Person, rng: np.random.Generator, hold: float, name: str) -> float:
    """A start time in the second half from which `person`'s head stays within 12 cm for `hold` s."""
    starts = np.arange(max(1.0, 0.4 * scene.duration), scene.duration - hold - 0.5, 0.2)
    rng.shuffle(starts)
    for t0 in starts:
        t = np.linspace(t0, t0 + hold, 12)
        head = body(person, t, scene.room.floor_z).center[:, 0]
        if np.linalg.norm(head - head[0], axis=1).max() < 0.12:
            return float(t0)
    raise ValueError(f"condition {name!r}: {person.id} never keeps still for {hold:.1f} s in the second half of "
                     f"this {scene.duration:g} s {scene.scenario!r} scene")


def _head_at(scene: Scene, person: Person, t: float) -> np.ndarray:
    return body(person, np.array([t]), scene.room.floor_z).center[0, 0]


def _occlusion_person(scene: Scene, rng: np.random.Generator) -> Scene:
    """A bystander walks in from outside every view, stands 0.55-0.9 m in front of the (still) target
    on the line to one camera, tall enough for their head to be on that line, for 2.2-3 s, and walks
    out again."""
    target = _target(scene)
    hold = rng.uniform(2.2, 3.0)
    t0 = _still_window(scene, target, rng, hold + 0.4, "occlusion-person")
    head = _head_at(scene, target, t0 + hold / 2)
    spot = None
    for cam in rng.permutation(list(scene.rig.cameras)):
        centre = scene.rig.cameras[cam].center.detach().numpy()
        towards = centre - head
        for distance in (0.9, 0.7, 0.55):
            step = distance / np.linalg.norm(towards[:2])
            candidate = head + step * towards  # on the line from the head to the camera
            if _clear_of_table(scene, candidate[:2]):
                spot = candidate
                break
        if spot is not None:
            break
    if spot is None:
        raise ValueError(f"condition 'occlusion-person': the table lies between {target.id} and every camera")
    bystander = _visitor(scene, rng, spot[:2], t0, hold)
    floor = scene.room.floor_z
    for _ in range(2):  # the head's height grows nearly in proportion to the body's
        ratio = (spot[2] - floor) / (_head_at(scene, bystander, t0 + hold / 2)[2] - floor)
        bystander = dataclasses.replace(bystander, height=float(np.clip(bystander.height * ratio, 1.6, 2.05)))
    return dataclasses.replace(scene, people=(*scene.people, bystander))


def _head_coverage(view: View, person: str, people_block: bool, boxes_block: bool) -> np.ndarray:
    """(F,) share of `person`'s camera-facing head surface hidden from the camera by other people
    (`people_block`) and moving objects (`boxes_block`)."""
    origin = view.camera.center.detach().numpy()
    b = view.bodies[person]
    k = np.arange(HEAD_SAMPLES) + 0.5
    z = 1 - 2 * k / HEAD_SAMPLES
    phi = np.pi * (1 + 5**0.5) * k
    u = np.stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z], -1)  # (S, 3) sphere
    axes, centre = b.axes[:, 0], b.center[:, 0]  # (F, 3, 3), (F, 3)
    points = centre[:, None] + np.einsum("fij,sj->fsi", axes, u)  # (F, S, 3)
    normals = np.einsum("fji,sj->fsi", np.linalg.inv(axes), u)
    facing = np.einsum("fsi,fsi->fs", normals, origin - points) > 0
    rays = points - origin
    hidden = np.zeros(facing.shape, dtype=bool)
    if people_block:
        for pid, other in view.bodies.items():
            if pid != person:
                s = ray_ellipsoid(origin, rays[:, :, None], other.center[:, None], other.axes[:, None])
                hidden |= (s < 1.0 - 1e-9).any(axis=-1)
    if boxes_block:
        for f, t in enumerate(view.times):
            for box in view.scene.effects.occluders:
                if box.span[0] <= t < box.span[1]:
                    flat = box.at(t)
                    hidden[f] |= ray_box(origin, rays[f], flat.center, flat.rotation, flat.half)[0] < 1.0 - 1e-9
    return np.where(facing.any(1), (hidden & facing).sum(1) / np.maximum(facing.sum(1), 1), 0.0)


def _occluded_on(people_block: bool, boxes_block: bool) -> Callable[[View], dict[str, np.ndarray]]:
    def on(view: View) -> dict[str, np.ndarray]:
        return {p.id: _in_image(view, p.id) & (_head_coverage(view, p.id, people_block, boxes_block) >= COVERED)
                for p in view.scene.people}
    return on


def _occlusion_object(scene: Scene, rng: np.random.Generator) -> Scene:
    """A 0.7 x 0.8 m board slides in front of each camera in turn, 1.2 m from it on the line to the
    target's head, stays 2-2.6 s and slides out (0.6 s each way), while the target moves."""
    target = _target(scene)
    hold = rng.uniform(2.0, 2.6)
    cams = list(scene.rig.cameras)
    start = _busy(scene, rng, hold + 1.2 + (len(cams) - 1) * 1.0)
    boxes = list(scene.effects.occluders)
    for k, cam in enumerate(cams):
        t0 = start + k * 1.0 + 0.6
        centre = scene.rig.cameras[cam].center.detach().numpy()
        ray = _head_at(scene, target, t0 + hold / 2) - centre
        ray /= np.linalg.norm(ray)
        spot = centre + 1.2 * ray
        normal = np.array([ray[0], ray[1], 0.0]) / np.hypot(ray[0], ray[1])
        side = np.array([-normal[1], normal[0], 0.0])
        track = Trajectory(np.array([t0 - 0.6, t0, t0 + hold, t0 + hold + 0.6]),
                           np.stack([spot + side, spot, spot, spot - side]))
        color = tuple(float(c) for c in rng.uniform(0.3, 0.8) * np.array([1.0, 0.92, 0.78]))
        boxes.append(MovingBox(track, np.stack([normal, side, [0.0, 0.0, 1.0]], axis=1), np.array([0.01, 0.35, 0.4]),
                               color, (t0 - 0.6, t0 + hold + 0.6)))
    return _with(scene, occluders=tuple(boxes))


def _out_of_view(scene: Scene, rng: np.random.Generator) -> Scene:
    """The target, standing, walks out of every view (past the "south" waypoint to the "exit"), stays
    out 1.5-2.5 s and comes back to where their own route then is."""
    target = _target(scene)
    shift = _shift(scene)
    south, exit_ = table_point(shift, *WAYPOINTS["south"]), table_point(shift, *WAYPOINTS["exit"])
    away = rng.uniform(1.5, 2.5)
    speed = 1.1
    starts = np.arange(max(1.0, 0.35 * scene.duration), scene.duration - 2.0, 0.2)
    rng.shuffle(starts)
    for t0 in starts:
        p0 = target.position(t0)
        out_s = (np.linalg.norm(south - p0) + np.linalg.norm(exit_ - south)) / speed
        t1 = t0 + out_s + away + out_s
        for _ in range(2):  # the way back depends on where the route is at t1
            back = (np.linalg.norm(exit_ - south) + np.linalg.norm(target.position(t1) - south)) / speed
            t1 = t0 + out_s + away + back
        grid = np.linspace(t0, t1, 50)
        if t1 < scene.duration - 0.5 and target.posture(grid).min() > 0.99:
            break
    else:
        raise ValueError(f"condition 'out-of-view': {target.id} is never standing long enough to walk out and "
                         f"back in this {scene.duration:g} s {scene.scenario!r} scene")
    p1 = target.position(t1)
    legs_out = np.linalg.norm(south - p0) / speed
    legs_back = np.linalg.norm(p1 - south) / speed
    keys = [(t0, p0), (t0 + legs_out, south), (t0 + out_s, exit_), (t0 + out_s + away, exit_),
            (t1 - legs_back, south), (t1, p1)]
    return _replace_person(scene, dataclasses.replace(target, position=_spliced(target.position, keys)))


def _spliced(track: Trajectory, keys: Sequence[tuple[float, Any]]) -> Trajectory:
    """`track` with its keyframes from the first to the last time of `keys` (time, value of the whole
    track at that time, sway included) replaced by them; the sway carries on."""
    t0, t1 = keys[0][0], keys[-1][0]
    before, after = [t for t in track.times if t < t0 - 1e-3], [t for t in track.times if t > t1 + 1e-3]
    values = [track(t) - _sway(track, t) for t in before] \
        + [np.atleast_1d(np.asarray(v, dtype=float)) - _sway(track, t) for t, v in keys] \
        + [track(t) - _sway(track, t) for t in after]
    return Trajectory(np.array([*before, *(k[0] for k in keys), *after]), np.stack(values), track.sway_amp,
                      track.sway_freq, track.sway_phase)


def _sway(track: Trajectory, t: float) -> np.ndarray:
    """The sway part of `track` at `t`."""
    if not len(track.sway_freq):
        return np.zeros(track.dim)
    return np.sin(2 * np.pi * t * track.sway_freq + track.sway_phase) @ track.sway_amp


def _out_of_view_on(view: View) -> dict[str, np.ndarray]:
    return {p.id: ~_in_image(view, p.id) for p in view.scene.people}


def _window(effect: str, length: tuple[float, float], value: Callable[[np.random.Generator], float],
            busy: bool = False):
    """A condition that adds one window of `effect` (in the second half; where the target moves if `busy`)."""
    def apply(scene: Scene, rng: np.random.Generator) -> Scene:
        n = rng.uniform(*length)
        start = _busy(scene, rng, n) if busy else _late(rng, scene.duration, n)
        return _with(scene, **{effect: (*getattr(scene.effects, effect), (start, start + n, value(rng)))})
    return apply


def _window_on(effect: str) -> Callable[[View], dict[str, np.ndarray]]:
    def on(view: View) -> dict[str, np.ndarray]:
        return view.everyone(in_windows(getattr(view.scene.effects, effect), view.times))
    return on


# --- audio -------------------------------------------------------------------------------------------------


def _interferer(scene: Scene, rng: np.random.Generator) -> Scene:
    """A loudspeaker (or fan) on a shelf by the whiteboard wall, in every camera's view and as far from
    the target as that allows, INTERFERER_DB louder than a talker, for 3-4.5 s; what it plays is drawn
    (music, speech, fan)."""
    length = rng.uniform(3.0, 4.5)
    start = _late(rng, scene.duration, length)
    shift = _shift(scene)
    table_z = float(scene.rig.mics.positions[:, 2].mean())
    target = _target(scene).position(np.linspace(0, scene.duration, 20)).mean(0)
    spots = [np.array([*table_point(shift, 1.7, y), table_z + 0.35]) for y in (-1.4, -0.9, 0.9, 1.4)]
    seen = [all(bool(c.is_visible(p[None])[0]) for c in scene.rig.cameras.values()) for p in spots]
    far = sorted(range(len(spots)), key=lambda k: (not seen[k], -np.linalg.norm(spots[k][:2] - target)))
    position = spots[far[0]] + [0.0, rng.uniform(-0.1, 0.1), 0.0]
    speaker = OrientedBox(position - [0, 0, 0.05], np.eye(3), np.array([0.12, 0.12, 0.2]), "chair")
    room = dataclasses.replace(scene.room, boxes=(*scene.room.boxes, speaker))
    source = Interferer(position, str(rng.choice(KINDS)), ((start, start + length, INTERFERER_DB),),
                        int(rng.integers(1 << 30)))
    return _with(dataclasses.replace(scene, room=room), interferer=source)


def _interferer_on(view: View) -> dict[str, np.ndarray]:
    source = view.scene.effects.interferer
    return view.everyone(in_windows(source.windows, view.times))


def _target_silent(scene: Scene, rng: np.random.Generator) -> Scene:
    """The target falls silent for two stretches of 2-3.5 s in the second half while the next person
    talks throughout them."""
    _need_people(scene, 2, "target-silent")
    target = _target(scene)
    other = next(p for p in scene.people if p.id != target.id)
    first = rng.uniform(2.0, 3.5)
    second = rng.uniform(2.0, 3.5)
    gap = rng.uniform(1.0, 2.0)
    start = _late(rng, scene.duration, first + gap + second)
    gaps = [(start, start + first), (start + first + gap, start + first + gap + second)]
    quiet = _without(target.speech, gaps)
    talk = SpeechActivity(merged([*other.speech.intervals.tolist(), *[[a - 0.2, b + 0.2] for a, b in gaps]]))
    scene = _replace_person(scene, dataclasses.replace(target, speech=quiet))
    return _replace_person(scene, dataclasses.replace(other, speech=talk))


def _without(activity: SpeechActivity, gaps: list[tuple[float, float]]) -> SpeechActivity:
    """`activity` with the intervals `gaps` cut out (spurts under 0.1 s left over are dropped)."""
    out = []
    for a, b in activity.intervals:
        pieces = [[a, b]]
        for g0, g1 in gaps:
            pieces = [q for s, e in pieces for q in ([s, min(e, g0)], [max(s, g1), e]) if q[1] - q[0] > 0]
        out += [q for q in pieces if q[1] - q[0] >= 0.1]
    return SpeechActivity(np.asarray(out, dtype=float).reshape(-1, 2))


def _target_silent_on(view: View) -> dict[str, np.ndarray]:
    target = _target(view.scene)
    others = [p for p in view.scene.people if p.id != target.id]
    someone = np.zeros(len(view.times), dtype=bool)
    for p in others:
        someone |= p.speech.active(view.times)
    return {target.id: ~target.speech.active(view.times) & someone}


TURN_AWAY_S = (2.5, 3.5)
"""`reverb`: range of the time the target spends turned away from the arrays, seconds (0.6 s of it to
turn each way)."""


def _reverb(scene: Scene, rng: np.random.Generator) -> Scene:
    """RT60 REVERB_RT60 and directional mouths; the target turns (body yaw, the head straight) to face
    away from the arrays for 2.5-3.5 s in the second half, starting where they talk most (a talker
    turning to a screen or a window). A walker's heading follows the walk, so the turn shows where the
    target stands or sits."""
    target = _target(scene)
    length = rng.uniform(*TURN_AWAY_S)
    starts = _late_starts(scene, length, 0.5)
    grid = starts[:, None] + np.linspace(0.0, length, 16)
    talk = target.speech.active(grid.ravel()).reshape(grid.shape).mean(1)
    t0 = float(rng.choice(starts[talk >= talk.max() - 1e-9]))
    t1 = t0 + length
    centroid = scene.rig.mics.positions.numpy().mean(0)[:2]
    yaw = target.yaw
    keys, last = [], float(yaw(t0)[0])
    for t in (t0 + 0.6, t1 - 0.6):
        away = target.position(t) - centroid
        angle = float(np.arctan2(away[1], away[0]))
        last = angle + 2 * np.pi * np.round((last - angle) / (2 * np.pi))  # the nearer way round, no spin
        keys.append(last)
    turn = (t0, t0 + 0.6, t1 - 0.6, t1)
    body_yaw = _spliced(yaw, list(zip(turn, [yaw(t0), *keys, yaw(t1)])))
    head = target.head_yaw
    head_yaw = _spliced(head, list(zip(turn, [head(t0), 0.0, 0.0, head(t1)])))
    scene = _replace_person(scene, dataclasses.replace(target, yaw=body_yaw, head_yaw=head_yaw))
    return _with(scene, rt60=REVERB_RT60, directivity=MOUTH_DIRECTIVITY)


def _facing_away_on(view: View) -> dict[str, np.ndarray]:
    """Per person, the frames where the mouth's gain towards the microphones' centroid is at most
    AWAY_GAIN: the direct sound is weak, the room's reflections and tail are not."""
    centroid = view.scene.rig.mics.positions.numpy().mean(0)
    p = MOUTH_DIRECTIVITY
    out = {}
    for person in view.scene.people:
        b = view.bodies[person.id]
        towards = centroid - mouth(b)
        cos = np.einsum("fi,fi->f", face_direction(b), towards / np.linalg.norm(towards, axis=1, keepdims=True))
        out[person.id] = p + (1 - p) * cos <= AWAY_GAIN
    return out


CONDITIONS: dict[str, Condition] = {c.name: c for c in (
    Condition("dark", "vision", "the light dims to 6 % (0.8 s), then goes off for 1-3 s", _dark, _dark_on),
    Condition("flicker", "vision", "the light flickers (40-160 ms steps between 2-8 % and 50-100 %) for 2-3 s",
              _flicker, _flicker_on),
    Condition("look-alike", "vision", "the target's twin stands in front of the target on the line to each camera "
              "in turn (1.2-1.6 s each), then walks away",
              _look_alike, _look_alike_on),
    Condition("occlusion-person", "vision", "a bystander stands in front of the still target for 2.2-3 s",
              _occlusion_person, _occluded_on(True, False)),
    Condition("occlusion-object", "vision", "a board slides in front of each camera in turn, 2-2.6 s each",
              _occlusion_object, _occluded_on(False, True)),
    Condition("out-of-view", "vision", "the target walks out of every view for 1.5-2.5 s and back",
              _out_of_view, _out_of_view_on),
    Condition("shake", "vision", f"the cameras shake ({np.degrees(SHAKE_RMS):.1f} deg RMS per frame) for 2.5-4 s",
              _window("shake", (2.5, 4.0), lambda rng: SHAKE_RMS, busy=True), _window_on("shake")),
    Condition("blur", "vision", f"strong camera motion blur ({BLUR_PX[0]:g}-{BLUR_PX[1]:g} px) for 2-3.5 s",
              _window("blur", (2.0, 3.5), lambda rng: float(rng.uniform(*BLUR_PX)), busy=True), _window_on("blur")),
    Condition("interferer", "audio", f"a loudspeaker or fan {INTERFERER_DB:g} dB above the talkers for 3-4.5 s",
              _interferer, _interferer_on),
    Condition("target-silent", "audio", "the target is silent for two 2-3.5 s stretches while another talks",
              _target_silent, _target_silent_on),
    Condition("reverb", "audio", f"strong reverberation, RT60 {REVERB_RT60:g} s, and directional mouths (p "
              f"{MOUTH_DIRECTIVITY:g}) throughout; labelled where a talker faces away from the arrays",
              _reverb, _facing_away_on),
    Condition("noise", "audio", f"diffuse noise at {NOISE_SNR_DB:g} dB SNR for 3-4.5 s",
              _window("noise", (3.0, 4.5), lambda rng: NOISE_SNR_DB), _window_on("noise")),
)}
"""Condition name -> Condition, in the order they are applied."""

PRESETS: dict[str, tuple[str, ...]] = {"meeting": ("dark", "interferer", "reverb", "target-silent")}
"""Names that stand for several conditions at once."""


def condition_names(names: Sequence[str] | str | None) -> tuple[str, ...]:
    """Checked condition names in CONDITIONS order, presets expanded; `names` may be comma-separated."""
    if not names:
        return ()
    if isinstance(names, str):
        names = [n for n in names.split(",") if n]
    expanded = []
    for name in names:
        if name in PRESETS:
            expanded += PRESETS[name]
        elif name in CONDITIONS:
            expanded.append(name)
        else:
            raise ValueError(f"conditions: unknown {name!r}; expected some of {', '.join([*CONDITIONS, *PRESETS])}")
    return tuple(n for n in CONDITIONS if n in expanded)


def apply_conditions(scene: Scene, names: Sequence[str] | str | None) -> Scene:
    """`scene` with the conditions `names` applied (see the module docstring)."""
    names = condition_names(names)
    for k, name in enumerate(CONDITIONS):
        if name in names:
            scene = CONDITIONS[name].apply(scene, np.random.default_rng([scene.seed, CONDITION_STREAM, k]))
    return dataclasses.replace(scene, conditions=names)


def condition_labels(scene: Scene, frames: Mapping[str, np.ndarray],
                     truth: Mapping[str, Mapping[str, GroundTruth]]) -> ConditionLabels:
    """The labels of `scene`'s conditions for each camera's frame numbers `frames` (F,) and its ground
    truth `truth` (as `truth.ground_truth` gives it); frame indices count from each camera's first frame."""
    rows = []
    if not scene.conditions:
        return labels_from_rows(rows)
    for cam, numbers in frames.items():
        numbers = np.asarray(numbers, dtype=np.int64)
        times = numbers / scene.fps
        bodies = {p.id: body(p, times, scene.room.floor_z) for p in scene.people}
        view = View(scene, cam, list(scene.rig.cameras).index(cam), numbers, times, truth[cam], bodies)
        for name in scene.conditions:
            condition = CONDITIONS[name]
            for person, on in condition.on(view).items():
                phases = [("on", on)]
                if condition.modality == "vision":
                    phases.append(("after", _after(on, times)))
                for phase, mask in phases:
                    rows += [(int(i), cam, person, name, condition.modality, phase) for i in np.flatnonzero(mask)]
    return labels_from_rows(rows)


def _after(on: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Frames not `on` within RECOVERY_S seconds after an `on` frame."""
    last = np.where(on, times, -np.inf)
    last = np.maximum.accumulate(last)
    return ~on & (times - last <= RECOVERY_S + 1e-9)
