"""The scenario library: each scenario is a function (seed, duration, rig) -> Scene.

Positions are metres relative to the table's centre (the microphones' centroid), in the AV16.3 frame
(x towards the whiteboard wall, which all three cameras face; y along the table). The cameras share
the view of the table's +x side and its +y end; a person standing on the +x side leaves cam2's view at
y < -1.6 and every camera's at y < -2.2.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

import avgeom
from avgeom import Rig

from .activity import SILENT, conversation
from .conditions import apply_conditions, condition_names
from .scene import Person, Scene
from .staging import (
    FACING_CAMERAS,
    ROUTES,
    SEATS,
    WAYPOINTS,
    Chair,
    Itinerary,
    furnished_room,
    make_person,
    random_looks,
    seated,
    table_point,
)


def sot_sit(seed: int, duration: float = 15.0, rig: Rig | None = None) -> Scene:
    """One person seated at the table, talking with pauses, turning the head and nodding."""
    def cast(rng, shift, duration):
        chairs = _chairs(shift, "ABC")
        own = chairs[int(rng.integers(3))]
        return chairs, [(seated(own).pause(duration), conversation(rng, duration, 1)[0], 0.9)]
    return _scene("sot-sit", seed, duration, rig, cast)


def sot_stand(seed: int, duration: float = 15.0, rig: Rig | None = None) -> Scene:
    """One person standing by the whiteboard, presenting: talks with pauses, steps aside now and then."""
    def cast(rng, shift, duration):
        return [], [(_presenter(rng, shift, duration, rng.uniform(-0.4, 0.4)), conversation(rng, duration, 1)[0], 0.6)]
    return _scene("sot-stand", seed, duration, rig, cast)


def mot_stand(seed: int, duration: float = 15.0, rig: Rig | None = None) -> Scene:
    """Two people standing side by side by the whiteboard (0.6-0.8 m apart), in conversation."""
    def cast(rng, shift, duration):
        y = rng.uniform(-0.4, 0.2)
        apart = rng.uniform(0.6, 0.8)
        talk = conversation(rng, duration, 2)
        return [], [(_presenter(rng, shift, duration, y, step=0.1), talk[0], 0.6),
                    (_presenter(rng, shift, duration, y + apart, step=0.1), talk[1], 0.6)]
    return _scene("mot-stand", seed, duration, rig, cast)


def sot_walk(seed: int, duration: float = 15.0, rig: Rig | None = None) -> Scene:
    """One person walking round and talking, leaving and re-entering the cameras' views.

    Pauses facing the cameras, may sit down on the end chair and stand up again; at the exit waypoint
    they are out of every camera's view."""
    def cast(rng, shift, duration):
        chairs = _chairs(shift, "D")
        route = _wander(rng, shift, duration, "middle", chair=chairs[0], first=("south", "exit", "south"))
        return chairs, [(route, conversation(rng, duration, 1, talk=(1.5, 4.0))[0], 0.5)]
    return _scene("sot-walk", seed, duration, rig, cast)


def sot2_silent_second(seed: int, duration: float = 15.0, rig: Rig | None = None) -> Scene:
    """A seated talker and a second person who never speaks (CAV3D's SOT2).

    The silent one is seated too, or walks round, half of the seeds each."""
    def cast(rng, shift, duration):
        chairs = _chairs(shift, "ABCD")
        talker, other = rng.choice(3, size=2, replace=False)
        second = _wander(rng, shift, duration, "north", chair=chairs[3]) if rng.random() < 0.5 else \
            seated(chairs[other]).pause(duration)
        return chairs, [(seated(chairs[talker]).pause(duration), conversation(rng, duration, 1)[0], 0.9),
                        (second, SILENT, 0.6)]
    return _scene("sot2-silent-second", seed, duration, rig, cast)


def mot_sit(seed: int, duration: float = 15.0, rig: Rig | None = None) -> Scene:
    """Two seated people in conversation, taking turns and sometimes talking at once."""
    def cast(rng, shift, duration):
        chairs = _chairs(shift, "ABC")
        a, b = rng.choice(3, size=2, replace=False)
        talk = conversation(rng, duration, 2)
        return chairs, [(seated(chairs[a]).pause(duration), talk[0], 0.9),
                        (seated(chairs[b]).pause(duration), talk[1], 0.9)]
    return _scene("mot-sit", seed, duration, rig, cast)


def mot_cross(seed: int, duration: float = 15.0, rig: Rig | None = None) -> Scene:
    """Two people walking past each other, back and forth, while they talk.

    They walk the length of the room in opposite directions on near lanes, so they cross (the nearer
    one hides the other), stop to talk facing the cameras, and cross back."""
    def cast(rng, shift, duration):
        talk = conversation(rng, duration, 2)
        routes = []
        for lane, start in ((1.15, -1.7), (1.6, 1.8)):
            y0 = start + rng.uniform(-0.1, 0.1)
            r = Itinerary(table_point(shift, lane, y0), True, -np.sign(y0) * np.pi / 2).pause(rng.uniform(0.3, 1.2))
            while r.t < duration:
                other_end = -np.sign(r.position[1] - shift[1]) * abs(y0)
                r.walk(table_point(shift, lane, other_end), speed=rng.uniform(0.8, 1.1))
                r.pause(rng.uniform(1.0, 3.0), face=FACING_CAMERAS)
            routes.append(r)
        return [], [(routes[0], talk[0], 0.5), (routes[1], talk[1], 0.5)]
    return _scene("mot-cross", seed, duration, rig, cast)


def mot_occlude(seed: int, duration: float = 15.0, rig: Rig | None = None) -> Scene:
    """A person standing by the whiteboard and a second walking in front of them; both talk.

    The walker goes back and forth between the standing person and the cameras, hiding them from each
    camera in turn."""
    def cast(rng, shift, duration):
        talk = conversation(rng, duration, 2)
        stand = Itinerary(table_point(shift, 1.6, rng.uniform(-0.2, 0.4)), True, FACING_CAMERAS).pause(duration)
        walk = Itinerary(table_point(shift, 1.15, -1.7), True, np.pi / 2).pause(rng.uniform(0.2, 1.0))
        while walk.t < duration:
            y = -1.7 if walk.position[1] > shift[1] else 1.8
            walk.walk(table_point(shift, 1.15, y), speed=rng.uniform(0.6, 1.0))
            walk.pause(rng.uniform(0.5, 2.0), face=FACING_CAMERAS)
        return [], [(stand, talk[0], 0.7), (walk, talk[1], 0.4)]
    return _scene("mot-occlude", seed, duration, rig, cast)


def mot_three(seed: int, duration: float = 15.0, rig: Rig | None = None) -> Scene:
    """Three people: two seated at the table and one walking round; a three-way conversation."""
    def cast(rng, shift, duration):
        chairs = _chairs(shift, "ACD")
        talk = conversation(rng, duration, 3)
        walker = _wander(rng, shift, duration, "north", chair=chairs[2])
        return chairs, [(seated(chairs[0]).pause(duration), talk[0], 0.9),
                        (seated(chairs[1]).pause(duration), talk[1], 0.9), (walker, talk[2], 0.5)]
    return _scene("mot-three", seed, duration, rig, cast)


SCENARIOS: dict[str, Callable[..., Scene]] = {
    "sot-sit": sot_sit, "sot-stand": sot_stand, "sot-walk": sot_walk, "sot2-silent-second": sot2_silent_second,
    "mot-sit": mot_sit, "mot-stand": mot_stand, "mot-cross": mot_cross, "mot-occlude": mot_occlude,
    "mot-three": mot_three,
}
"""Scenario name -> function (seed, duration, rig) -> Scene."""


def make_scene(scenario: str, seed: int, duration: float | None = None, rig: str | Path | Rig = "av16.3",
               conditions: Sequence[str] | str | None = None) -> Scene:
    """The scene of `scenario` (a SCENARIOS name) with `seed` on `rig` (a Rig, a built-in rig's name or a
    calibration folder); `duration` in seconds (the scenario's default when None); `conditions`: names
    of `conditions.CONDITIONS` or presets (a list or a comma-separated string) to apply."""
    if scenario not in SCENARIOS:
        raise ValueError(f"scenario: unknown {scenario!r}; expected one of {', '.join(SCENARIOS)}")
    names = condition_names(conditions)  # checked before any work
    rig = rig if isinstance(rig, Rig) else avgeom.load_rig(rig)
    fn = SCENARIOS[scenario]
    scene = fn(seed, rig=rig) if duration is None else fn(seed, duration, rig)
    return apply_conditions(scene, names) if names else scene


def _scene(name: str, seed: int, duration: float, rig: Rig | None, cast: Callable) -> Scene:
    """Run a scenario's `cast(rng, table_centre (2,), duration) -> (chairs, [(route, speech, head spread)])`."""
    if not (duration > 0 and np.isfinite(duration)):
        raise ValueError(f"duration: expected a positive number of seconds, got {duration}")
    rig = rig or avgeom.load_rig("av16.3")
    rng = np.random.default_rng(seed)
    shift = rig.mics.positions[:, :2].mean(0).numpy()
    chairs, cast_list = cast(rng, shift, duration)
    room = furnished_room(rig, rng, chairs, duration)
    looks = random_looks(rng, len(cast_list))
    people: list[Person] = [make_person(rng, k, looks[k], route, duration, speech, spread)
                            for k, (route, speech, spread) in enumerate(cast_list)]
    return Scene(rig, room, tuple(people), float(duration), name, int(seed))


def _chairs(shift: np.ndarray, names: str) -> list[Chair]:
    return [Chair(shift[0] + SEATS[n][0], shift[1] + SEATS[n][1], SEATS[n][2]) for n in names]


def _presenter(rng: np.random.Generator, shift: np.ndarray, duration: float, y: float,
               step: float = 0.3) -> Itinerary:
    """Standing at (1.6, y) facing the cameras, stepping up to `step` m along the wall every 4-6 s."""
    route = Itinerary(table_point(shift, 1.6, y), True, FACING_CAMERAS).pause(rng.uniform(2.0, 4.0))
    while route.t < duration:
        route.walk(table_point(shift, 1.6, y + rng.uniform(-step, step)), speed=0.6)
        route.pause(rng.uniform(4.0, 6.0), face=FACING_CAMERAS + rng.uniform(-0.3, 0.3))
    return route


def _wander(rng: np.random.Generator, shift: np.ndarray, duration: float, start: str, chair: Chair | None,
            first: tuple[str, ...] = ()) -> Itinerary:
    """A random walk over WAYPOINTS, through `first` (neighbours in ROUTES) before choosing at random:
    pauses facing the cameras, and at "end", maybe a sit on `chair`."""
    here = start
    route = Itinerary(table_point(shift, *WAYPOINTS[here]), True, FACING_CAMERAS).pause(rng.uniform(0.5, 1.5))
    planned = list(first)
    while route.t < duration:
        if here == "end" and chair is not None and rng.random() < 0.6:
            route.sit(chair, rng.uniform(2.0, 5.0)).stand()
        here = planned.pop(0) if planned else str(rng.choice(ROUTES[here]))
        route.walk(table_point(shift, *WAYPOINTS[here]), speed=rng.uniform(0.7, 1.1))
        route.pause(rng.uniform(0.8, 3.0), face=FACING_CAMERAS + rng.uniform(-0.4, 0.4))
    return route
