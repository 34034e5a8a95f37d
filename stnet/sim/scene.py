"""The 3D scene: a room box with a table, chairs and wall decorations, lights, and 1-3 people.

World frame and units are the rig's (AV16.3: metres, z = 0 on the table plane, z up). Everything that
moves is a `Trajectory`, a smooth function of time, so any instant can be rendered or heard exactly.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from avgeom import Rig

from .activity import SpeechActivity
from .motion import Trajectory

TABLE_HEIGHT = 0.75
"""Table top above the floor, metres (the floor is at table_z - TABLE_HEIGHT)."""

STRIDE = 1.4
"""Distance of one gait cycle (two steps), metres."""


@dataclass(frozen=True)
class OrientedBox:
    """An oriented box: centre (3,), rotation (3, 3) whose columns are its axes in the world, half sizes (3,)."""

    center: np.ndarray
    rotation: np.ndarray
    half: np.ndarray
    material: str


@dataclass(frozen=True)
class Decoration:
    """A rectangle on a wall: the wall is (axis, side) of the room box (side 0 = lo, 1 = hi); `rect` is
    (a0, a1, b0, b1) metres on the wall's two other axes in increasing axis order."""

    axis: int
    side: int
    rect: tuple[float, float, float, float]
    material: str
    color: tuple[float, float, float]


@dataclass(frozen=True)
class Light:
    """A point light at `position` (3,) with an intensity track (D = 1, about 0-1) and an RGB colour."""

    position: np.ndarray
    intensity: Trajectory
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class Room:
    """Room box lo/hi (3,) metres, static boxes (table, chairs), wall decorations,
    lights with an ambient level, and the colours and seed of the procedural surface textures."""

    lo: np.ndarray
    hi: np.ndarray
    boxes: tuple[OrientedBox, ...]
    decorations: tuple[Decoration, ...]
    lights: tuple[Light, ...]
    ambient: Trajectory
    wall_color: tuple[float, float, float]
    floor_color: tuple[float, float, float]
    texture_seed: int

    @property
    def floor_z(self) -> float:
        return float(self.lo[2])



@dataclass(frozen=True)
class Appearance:
    """What a person looks like; colours are RGB in [0, 1]. Hair covers the head above an elevation that
    goes from `hairline` (front, radians) to `hair_back` (back of the head)."""

    skin: tuple[float, float, float]
    hair: tuple[float, float, float]
    hairline: float
    hair_back: float
    eyes: tuple[float, float, float]
    top: tuple[float, float, float]
    top2: tuple[float, float, float]
    pattern: str  # solid | hstripes | vstripes | checks | dots
    pattern_scale: float  # stripes or checks per unit of the torso's local coordinates
    bottom: tuple[float, float, float]
    shoes: tuple[float, float, float]
    long_sleeves: bool
    beard: bool
    glasses: bool


@dataclass(frozen=True)
class Person:
    """A person: height (m), appearance, and tracks over time.

    `position` (D = 2) is the pelvis' floor position; `posture` (D = 1) 0 sitting ... 1 standing;
    `yaw` (D = 1) the body's facing direction (radians from +x) when not walking (a walking body faces
    where it goes); `head_yaw`, `head_pitch` (D = 1) turn the head relative to the body (pitch > 0
    looks down). `speech` holds the talk spurts; `f0` is the voice's mean pitch in Hz.
    """

    id: str
    height: float
    appearance: Appearance
    position: Trajectory
    posture: Trajectory
    yaw: Trajectory
    head_yaw: Trajectory
    head_pitch: Trajectory
    speech: SpeechActivity
    f0: float
    voice_seed: int = 0

    def walked(self, t: np.ndarray) -> np.ndarray:
        """Distance walked since the first keyframe at times `t` (...), metres (drives the gait)."""
        grid, dist = self._walk_table
        return np.interp(np.asarray(t, dtype=float), grid, dist)

    @functools.cached_property
    def _walk_table(self) -> tuple[np.ndarray, np.ndarray]:
        t0, t1 = self.position.times[0], self.position.times[-1]
        grid = np.linspace(t0, t1, max(2, int((t1 - t0) * 100) + 1))
        speed = np.linalg.norm(self.position.velocity(grid), axis=-1)
        dist = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(grid))])
        return grid, dist


Window = tuple[float, float, float]
"""A time window [start, end) seconds with a value (what the value means depends on the effect)."""


@dataclass(frozen=True)
class FlatBox:
    """A box drawn in one flat colour: centre (3,), rotation (3, 3) (columns: its axes), half sizes (3,), RGB."""

    center: np.ndarray
    rotation: np.ndarray
    half: np.ndarray
    color: tuple[float, float, float]


@dataclass(frozen=True)
class MovingBox:
    """An oriented box that moves: its centre follows `center` (D = 3, world metres); `rotation` (3, 3)
    and `half` sizes (3,) as in `OrientedBox`; a flat RGB `color`; it is there during `span` [start, end) s."""

    center: Trajectory
    rotation: np.ndarray
    half: np.ndarray
    color: tuple[float, float, float]
    span: tuple[float, float]

    def at(self, t: float) -> FlatBox:
        """The box at time `t` (s)."""
        return FlatBox(self.center(t), self.rotation, self.half, self.color)


@dataclass(frozen=True)
class Interferer:
    """A loudspeaker or fan at `position` (3,) world metres playing `kind` ("music", "speech" or "fan")
    in `windows` (level: dB above the talkers' speech level, SPEECH_RMS at 1 m)."""

    position: np.ndarray
    kind: str
    windows: tuple[Window, ...]
    seed: int


@dataclass(frozen=True)
class Effects:
    """What conditions add to a scene (all empty by default: a plain scene).

    light: windows of a light level (fraction of the normal lighting, lamps and ambient alike);
    flicker: the windows in which the light flickers (their value is unused);
    shake: windows of per-frame camera jitter (RMS rotation angle, radians), drawn per (camera, frame);
    blur: windows of camera motion blur (blur length in pixels), direction drawn per (camera, frame);
    occluders: objects moving through the room; interferer: a directional noise source; noise: windows
    of diffuse noise (SNR in dB against the speech); rt60: reverberation time (s) that replaces the
    setting; directivity: the mouths' cardioid-family pattern p (`stnet.sim.audio`; None: omnidirectional);
    target: the person most conditions aim at; look_alike: persons dressed alike."""

    light: tuple[Window, ...] = ()
    flicker: tuple[Window, ...] = ()
    shake: tuple[Window, ...] = ()
    blur: tuple[Window, ...] = ()
    occluders: tuple[MovingBox, ...] = ()
    interferer: Interferer | None = None
    noise: tuple[Window, ...] = ()
    rt60: float | None = None
    directivity: float | None = None
    target: str = "person1"
    look_alike: tuple[str, ...] = ()


def window_value(windows: tuple[Window, ...], t: np.ndarray | float, default: float) -> np.ndarray:
    """The value of the window holding each time `t` (...) s (the last one listed wins), else `default`."""
    t = np.asarray(t, dtype=float)
    out = np.full(t.shape, float(default))
    for start, end, value in windows:
        out[(t >= start) & (t < end)] = value
    return out


def in_windows(windows: tuple[Window, ...], t: np.ndarray | float) -> np.ndarray:
    """True at times `t` (...) s inside any of `windows`."""
    t = np.asarray(t, dtype=float)
    out = np.zeros(t.shape, dtype=bool)
    for start, end, _ in windows:
        out |= (t >= start) & (t < end)
    return out


@dataclass(frozen=True)
class Scene:
    """A scene to render and hear: rig, room, people, duration (s), the scenario's name and seed, and
    the conditions applied (names) with their effects."""

    rig: Rig
    room: Room
    people: tuple[Person, ...]
    duration: float
    scenario: str
    seed: int
    conditions: tuple[str, ...] = ()
    effects: Effects = Effects()

    @property
    def fps(self) -> float:
        return float(self.rig.fps)

    @property
    def fs(self) -> int:
        return int(self.rig.fs)


def room_box_for(rig: Rig, height: float = 2.4) -> tuple[np.ndarray, np.ndarray, float]:
    """(lo, hi, table_z) of a room for `rig`: the rig's own room (`rig.room_box`, from its rig file) when
    it states one; otherwise the rig's source box in x, y, grown to hold every camera 0.1 m inside, from
    the floor (TABLE_HEIGHT below the mics' mean height, where the table top is) up to `height` metres
    above it (or higher if a camera needs it)."""
    table_z = float(rig.mics.positions[:, 2].mean())
    if rig.room_box is not None:
        return rig.room_box[0].numpy().astype(float), rig.room_box[1].numpy().astype(float), table_z
    lo, hi = (b.numpy().astype(float) for b in rig.source_box)
    centres = np.stack([c.center.detach().numpy() for c in rig.cameras.values()])
    floor = table_z - TABLE_HEIGHT
    lo = np.array([min(lo[0], centres[:, 0].min() - 0.1), min(lo[1], centres[:, 1].min() - 0.1), floor])
    top = max(floor + height, centres[:, 2].max() + 0.1)
    hi = np.array([max(hi[0], centres[:, 0].max() + 0.1), max(hi[1], centres[:, 1].max() + 0.1), top])
    return lo, hi, table_z


def yaw_rotation(yaw: float) -> np.ndarray:
    """Rotation (3, 3) about z by `yaw` radians."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
