"""Building blocks for scenarios: the furnished room, people's looks, and itineraries (walk, pause, sit,
stand) turned into smooth tracks. All randomness comes from the generator passed in."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from avgeom import Rig

from .activity import SpeechActivity
from .body import SEAT_HEIGHT
from .motion import Trajectory, constant, with_sway
from .scene import Appearance, Decoration, Light, OrientedBox, Person, Room, room_box_for, yaw_rotation

TABLE_HALF = (0.55, 1.25)
"""Table half sizes along x and y (m), centred on the microphones."""

SKIN = [(0.98, 0.82, 0.7), (0.93, 0.74, 0.6), (0.84, 0.62, 0.47), (0.7, 0.5, 0.36), (0.55, 0.38, 0.27),
        (0.4, 0.27, 0.19)]
HAIR = [(0.08, 0.07, 0.07), (0.25, 0.16, 0.1), (0.42, 0.28, 0.16), (0.8, 0.68, 0.45), (0.55, 0.25, 0.12),
        (0.62, 0.62, 0.62)]
CLOTHES = [(0.75, 0.12, 0.12), (0.12, 0.3, 0.7), (0.15, 0.55, 0.25), (0.9, 0.75, 0.2), (0.95, 0.95, 0.93),
           (0.1, 0.1, 0.12), (0.55, 0.25, 0.6), (0.95, 0.5, 0.15), (0.35, 0.6, 0.8), (0.5, 0.5, 0.52),
           (0.6, 0.4, 0.25), (0.85, 0.45, 0.6)]
BOTTOMS = [(0.12, 0.14, 0.25), (0.2, 0.2, 0.22), (0.45, 0.38, 0.28), (0.08, 0.08, 0.08), (0.3, 0.35, 0.5)]
PATTERNS = ("solid", "hstripes", "vstripes", "checks", "dots")


FACING_CAMERAS = np.pi
"""Yaw of someone on the +x side looking at the cameras (towards -x)."""

SEATS = {"A": (1.0, -0.75, np.pi), "B": (1.0, 0.0, np.pi), "C": (1.0, 0.75, np.pi), "D": (0.4, 1.7, -np.pi / 2)}
"""Chairs on the table's +x side (A, B, C) and at its +y end (D): (x, y, sitter's yaw)."""

WAYPOINTS = {"south": (1.45, -1.4), "middle": (1.45, 0.0), "north": (1.45, 1.7), "end": (0.8, 1.72),
             "exit": (1.45, -2.5)}
"""Walkable points behind the +x chairs and round the +y end, all in every camera's view but "exit"
(on the way there the walker leaves cam2's view first, then cam3's and cam1's)."""

ROUTES = {"south": ("middle",), "middle": ("south", "north"), "north": ("middle", "end"), "end": ("north",),
          "exit": ("south",)}
"""Where a random walk may go next from each waypoint without crossing furniture ("exit" is reached only
by a planned excursion from "south")."""


def table_point(shift: np.ndarray, x: float, y: float) -> np.ndarray:
    """The floor point (x, y) relative to the table's centre `shift` (2,), in world metres."""
    return shift + np.array([x, y])


@dataclass(frozen=True)
class Chair:
    """A chair at floor position (x, y) whose sitter faces `yaw` radians."""

    x: float
    y: float
    yaw: float

    @property
    def forward(self) -> np.ndarray:
        return np.array([np.cos(self.yaw), np.sin(self.yaw)])

    def seat(self) -> np.ndarray:
        """Where a seated pelvis is, floor (x, y)."""
        return np.array([self.x, self.y]) + 0.05 * self.forward

    def front(self) -> np.ndarray:
        """Where someone stands before sitting down, floor (x, y)."""
        return np.array([self.x, self.y]) + 0.25 * self.forward


def furnished_room(rig: Rig, rng: np.random.Generator, chairs: list[Chair], duration: float) -> Room:
    """The rig's room with a table at the microphones, `chairs`, wall decorations placed at random and
    three ceiling lamps whose levels drift (and dim now and then) over `duration` seconds."""
    lo, hi, table_z = room_box_for(rig)
    floor = lo[2]
    cx, cy = (float(v) for v in rig.mics.positions[:, :2].mean(0))
    boxes = [OrientedBox(np.array([cx, cy, table_z - 0.02]), np.eye(3), np.array([*TABLE_HALF, 0.02]), "table")]
    leg_h = (table_z - 0.04 - floor) / 2
    for sx in (-1, 1):
        for sy in (-1, 1):
            centre = [cx + sx * (TABLE_HALF[0] - 0.06), cy + sy * (TABLE_HALF[1] - 0.06), floor + leg_h]
            boxes.append(OrientedBox(np.array(centre), np.eye(3), np.array([0.03, 0.03, leg_h]), "table"))
    for chair in chairs:
        boxes.extend(_chair_boxes(chair, floor))
    horizon = duration + 3.0
    decorations = _decorations(rng, lo, hi)
    lamps = _lamps(rng, hi, cy, horizon)
    ambient = with_sway(_drift(rng, 0.4, 0.06, horizon), rng, 0.02)
    wall = tuple(rng.uniform([0.78, 0.76, 0.7], [0.92, 0.9, 0.9]))
    carpet = tuple(rng.uniform([0.25, 0.25, 0.28], [0.45, 0.42, 0.5]))
    return Room(lo, hi, tuple(boxes), decorations, lamps, ambient, wall, carpet, int(rng.integers(1 << 30)))


def _chair_boxes(chair: Chair, floor: float) -> list[OrientedBox]:
    R = yaw_rotation(chair.yaw)
    f = np.array([*chair.forward, 0.0])
    base = np.array([chair.x, chair.y, floor])
    up = np.array([0.0, 0.0, 1.0])
    leg = (SEAT_HEIGHT - 0.08) / 2
    return [OrientedBox(base + (SEAT_HEIGHT - 0.05) * up, R, np.array([0.22, 0.22, 0.03]), "chair"),
            OrientedBox(base - 0.2 * f + (SEAT_HEIGHT + 0.22) * up, R, np.array([0.025, 0.21, 0.2]), "chair"),
            OrientedBox(base + leg * up, R, np.array([0.03, 0.03, leg]), "chair")]


def _decorations(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray) -> tuple[Decoration, ...]:
    """A whiteboard, posters and a radiator under a window on the +x wall; a door on the +y wall."""
    z0 = lo[2]
    y_board = rng.uniform(-1.4, -0.2)
    decs = [Decoration(0, 1, (y_board, y_board + 1.6, z0 + 0.95, z0 + 2.0), "whiteboard", (1, 1, 1))]
    for y in (y_board - 1.0, y_board + 2.0):
        h = rng.uniform(0.5, 0.8)
        z = rng.uniform(z0 + 1.2, z0 + 1.5)
        decs.append(Decoration(0, 1, (y, y + 0.55, z, z + h), "poster", tuple(rng.choice(CLOTHES))))
    y_win = rng.uniform(-4.5, -3.2)
    decs.append(Decoration(0, 1, (y_win, y_win + 1.4, z0 + 1.0, z0 + 2.1), "window", (1, 1, 1)))
    decs.append(Decoration(0, 1, (y_win + 0.1, y_win + 1.3, z0 + 0.15, z0 + 0.7), "radiator", (0.85, 0.85, 0.85)))
    x_door = rng.uniform(lo[0] + 0.2, lo[0] + 1.0)
    wood = tuple(rng.uniform(0.35, 0.6, 3) * [1, 0.75, 0.5])
    decs.append(Decoration(1, 1, (x_door, x_door + 0.9, z0, z0 + 2.05), "door", wood))
    return tuple(decs)


def _lamps(rng: np.random.Generator, hi: np.ndarray, cy: float, horizon: float) -> tuple[Light, ...]:
    """Three warm ceiling lamps along the room's length."""
    z = hi[2] - 0.05
    lamps = []
    for y in (cy + 1.3, cy - 1.3, cy - 4.0):
        warm = tuple(np.array([1.0, 0.94, 0.82]) * rng.uniform(0.95, 1.05, 3))
        lamps.append(Light(np.array([rng.uniform(-0.3, 0.3), y, z]), _drift(rng, 0.5, 0.05, horizon, dim=True), warm))
    return tuple(lamps)


def _drift(rng: np.random.Generator, level: float, jitter: float, horizon: float, dim: bool = False) -> Trajectory:
    """A level that drifts by about `jitter` (relative) every 3-4 s up to `horizon` s; with `dim`, it may
    also dim to 40 % for a few seconds now and then (a lamp switched, a cloud)."""
    times = np.arange(0.0, horizon, 3.0) + rng.uniform(0, 1.0, int(np.ceil(horizon / 3.0)))
    times = np.sort(times)
    values = level * (1 + jitter * rng.standard_normal(len(times)))
    if dim:
        for k in np.flatnonzero(rng.random(len(times)) < 0.06):
            values[k] *= 0.4
    return Trajectory(times, values[:, None])


def random_looks(rng: np.random.Generator, n: int) -> list[Appearance]:
    """`n` appearances with distinct clothing, hair and (when possible) skin."""
    tops = rng.choice(len(CLOTHES), size=2 * n, replace=False)
    hair = rng.choice(len(HAIR), size=n, replace=False)
    skin = rng.choice(len(SKIN), size=n, replace=False)
    looks = []
    for i in range(n):
        long_hair = rng.random() < 0.4
        hair_back = rng.uniform(-0.9, -0.6) if long_hair else rng.uniform(-0.35, -0.1)
        looks.append(Appearance(
            skin=SKIN[skin[i]], hair=HAIR[hair[i]], hairline=float(rng.uniform(0.45, 0.7)), hair_back=float(hair_back),
            eyes=tuple(rng.choice([(0.08, 0.06, 0.05), (0.2, 0.3, 0.45), (0.25, 0.35, 0.2)])),
            top=CLOTHES[tops[2 * i]], top2=CLOTHES[tops[2 * i + 1]], pattern=str(rng.choice(PATTERNS)),
            pattern_scale=float(rng.integers(3, 8)), bottom=BOTTOMS[int(rng.integers(len(BOTTOMS)))],
            shoes=tuple(rng.uniform(0.05, 0.3) * np.ones(3)), long_sleeves=bool(rng.random() < 0.6),
            beard=bool(not long_hair and rng.random() < 0.25), glasses=bool(rng.random() < 0.3)))
    return looks


@dataclass
class Itinerary:
    """Keyframes of one person's floor position, posture and facing, built step by step."""

    position: np.ndarray
    standing: bool
    facing: float
    t: float = 0.0
    keys: dict = field(default_factory=lambda: {"pos": [], "posture": [], "yaw": []})

    def __post_init__(self) -> None:
        self.position = np.asarray(self.position, dtype=float)
        self._key()

    def walk(self, *waypoints: np.ndarray | tuple[float, float], speed: float = 1.0) -> Itinerary:
        """Walk through `waypoints` (floor (x, y)) at about `speed` m/s, then face where it went."""
        if not self.standing:
            raise ValueError("Itinerary.walk: stand up first")
        for p in waypoints:
            p = np.asarray(p, dtype=float)
            step = p - self.position
            self.t += max(float(np.linalg.norm(step)) / speed, 0.3)
            self.position = p
            self.facing = self._nearest_angle(np.arctan2(step[1], step[0]))
            self._key()
        return self

    def pause(self, duration: float, face: float | None = None) -> Itinerary:
        """Stay put for `duration` s, turning within the first 0.8 s to `face` (radians) if given."""
        if face is not None:
            self.t += min(0.8, duration)
            self.facing = self._nearest_angle(face)
            self._key()
            duration -= min(0.8, duration)
        self.t += duration
        self._key()
        return self

    def sit(self, chair: Chair, duration: float) -> Itinerary:
        """Walk to `chair`, sit down (1.2 s) and stay seated for `duration` s."""
        self.walk(chair.front(), speed=0.8)
        self.pause(0.4, face=chair.yaw)
        self.standing = False
        self.t += 1.2
        self.position = chair.seat()
        self._key()
        self.t += duration
        self._key()
        return self

    def stand(self) -> Itinerary:
        """Stand up (1.0 s), stepping forward."""
        self.standing = True
        self.t += 1.0
        self.position = self.position + 0.3 * np.array([np.cos(self.facing), np.sin(self.facing)])
        self._key()
        return self

    def tracks(self, rng: np.random.Generator) -> tuple[Trajectory, Trajectory, Trajectory]:
        """(position, posture, yaw) tracks, with a small sway of the position."""
        k = self.keys
        pos = _track(k["pos"])
        return with_sway(pos, rng, 0.015), _track(k["posture"]), _track(k["yaw"])

    def _key(self) -> None:
        posture = [1.0 if self.standing else 0.0]
        for name, value in (("pos", self.position), ("posture", posture), ("yaw", [self.facing])):
            entries = self.keys[name]
            if entries and self.t <= entries[-1][0]:
                entries[-1] = (entries[-1][0], np.asarray(value, float))
            else:
                entries.append((self.t, np.asarray(value, float)))

    def _nearest_angle(self, angle: float) -> float:
        """`angle` + 2 pi k closest to the current facing (so yaw keyframes never spin)."""
        return float(self.facing + (angle - self.facing + np.pi) % (2 * np.pi) - np.pi)


def _track(entries: list[tuple[float, np.ndarray]]) -> Trajectory:
    return Trajectory(np.array([e[0] for e in entries]), np.stack([e[1] for e in entries]))


def seated(chair: Chair) -> Itinerary:
    """An itinerary that starts seated on `chair`."""
    return Itinerary(chair.seat(), standing=False, facing=chair.yaw)


def glances(rng: np.random.Generator, duration: float, spread: float, every: tuple[float, float] = (1.5, 4.0),
            turn_away: float = 0.15) -> Trajectory:
    """Head yaw (relative to the body) turning to a new direction within ±`spread` rad every `every`
    seconds; with probability `turn_away` a turn goes to ±1.5 rad, showing the side of the head."""
    times, values, t = [0.0], [0.0], 0.0
    while t < duration:
        t += rng.uniform(*every)
        hold = rng.uniform(0.4, 1.0)
        target = rng.choice([-1.5, 1.5]) if rng.random() < turn_away else rng.uniform(-spread, spread)
        times += [t, t + hold]
        values += [float(target), float(target)]
    return Trajectory(np.array(times), np.array(values)[:, None])


def make_person(rng: np.random.Generator, index: int, look: Appearance, route: Itinerary, duration: float,
                speech: SpeechActivity, head_spread: float = 0.8) -> Person:
    """A person from a route and a speech activity; height and voice pitch drawn by sex."""
    female = bool(rng.random() < 0.5)
    height = float(rng.uniform(1.58, 1.75) if female else rng.uniform(1.7, 1.9))
    f0 = float(rng.uniform(175, 235) if female else rng.uniform(95, 135))
    position, posture, yaw = route.tracks(rng)
    nod = with_sway(constant(0.05), rng, 0.08, freqs=(0.21, 0.47))
    return Person(f"person{index + 1}", height, look, position, posture, yaw,
                  glances(rng, duration, head_spread), nod, speech, f0, int(rng.integers(1 << 30)))
