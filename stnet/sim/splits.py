"""The published benchmark splits on the AV16.3 rig that later work trains and evaluates on. Entries
are (scenario, seed, duration in seconds, conditions); with the defaults of `simulate` (RT60 0.4 s,
SNR 30 dB, procedural voices, JPEG frames) a seed always gives the same bytes.

- `av16.3-sim:train`: 12 sequences, 186 s (4650 frames per camera); `av16.3-sim:test`: 6 sequences,
  60 s (1500 frames per camera). No conditions.
- `av16.3-sim:robust`: the robustness test, one 12 s scene per condition (12) plus one `meeting` scene
  where vision and audio fail at once: 13 sequences, 156 s (3900 frames per camera).
- `av16.3-sim:robust-train`: the same conditions at other seeds and on other scenarios, 5 scenes of
  12 s per condition and for `meeting`: 65 sequences, 780 s (19500 frames per camera, 4.2 times
  `av16.3-sim:train`).
"""

from __future__ import annotations

from typing import NamedTuple


class SceneSpec(NamedTuple):
    """One scene of a split: scenario, seed, duration (s), condition names (or presets)."""

    scenario: str
    seed: int
    duration: float
    conditions: tuple[str, ...] = ()


ROBUST_SCENARIOS: dict[str, tuple[str, ...]] = {
    "dark": ("sot-walk", "mot-sit", "sot-sit", "mot-cross", "sot-stand"),
    "flicker": ("sot-walk", "mot-sit", "sot-stand", "mot-three", "mot-cross"),
    "look-alike": ("sot-stand", "mot-stand", "sot-stand", "mot-stand", "sot-stand"),
    "occlusion-person": ("sot-stand", "mot-stand", "sot-stand", "mot-stand", "sot-stand"),
    "occlusion-object": ("sot-walk", "sot-stand", "mot-sit", "sot2-silent-second", "mot-cross"),
    "out-of-view": ("sot-walk", "sot-stand", "mot-cross", "sot-walk", "mot-stand"),
    "shake": ("sot-walk", "sot-sit", "mot-cross", "mot-sit", "sot-stand"),
    "blur": ("sot-walk", "sot-sit", "mot-sit", "mot-cross", "sot-stand"),
    "interferer": ("sot-sit", "sot-walk", "mot-sit", "sot-stand", "mot-cross"),
    "target-silent": ("mot-stand", "mot-sit", "mot-cross", "mot-occlude", "mot-three"),
    "reverb": ("sot-sit", "sot-walk", "mot-sit", "sot-stand", "mot-three"),
    "noise": ("sot-stand", "sot-sit", "mot-cross", "sot-walk", "mot-sit"),
    "meeting": ("mot-cross", "mot-stand", "mot-three", "mot-sit", "mot-stand"),
}
"""Per condition (or preset), the scenarios of its robust scenes: the first for the test part (one where
the condition breaks its modality: light, shake and blur on a walker, whom a blinded tracker loses; so the
`meeting` test scene is two walkers in conversation; `reverb` on a seated talker, whom the stGCF finds
while they face the arrays),
all five (at other seeds) for the training part."""

ROBUST_TEST: tuple[SceneSpec, ...] = tuple(
    SceneSpec(scenarios[0], 3101 + k, 12.0, (name,)) for k, (name, scenarios) in enumerate(ROBUST_SCENARIOS.items()))

ROBUST_TRAIN: tuple[SceneSpec, ...] = tuple(
    SceneSpec(scenario, 4001 + 10 * k + j, 12.0, (name,))
    for k, (name, scenarios) in enumerate(ROBUST_SCENARIOS.items()) for j, scenario in enumerate(scenarios))

SPLITS: dict[str, tuple[SceneSpec, ...]] = {
    "av16.3-sim:train": tuple(SceneSpec(*e) for e in (
        ("sot-sit", 1101, 15.0), ("sot-sit", 1102, 12.0),
        ("sot-walk", 1103, 20.0), ("sot-walk", 1104, 15.0),
        ("sot2-silent-second", 1105, 15.0), ("sot2-silent-second", 1106, 12.0),
        ("mot-sit", 1107, 15.0), ("mot-cross", 1108, 15.0), ("mot-cross", 1109, 12.0),
        ("mot-occlude", 1110, 15.0), ("mot-occlude", 1111, 20.0), ("mot-three", 1112, 20.0),
    )),
    "av16.3-sim:test": tuple(SceneSpec(*e) for e in (
        ("sot-sit", 2101, 10.0), ("sot-walk", 2102, 10.0), ("sot2-silent-second", 2103, 10.0),
        ("mot-cross", 2104, 10.0), ("mot-occlude", 2105, 10.0), ("mot-three", 2106, 10.0),
    )),
    "av16.3-sim:robust": ROBUST_TEST,
    "av16.3-sim:robust-train": ROBUST_TRAIN,
}
"""Split name -> its scenes."""

FAMILY = {"av16.3-sim": ("av16.3-sim:train", "av16.3-sim:test")}
"""Names that stand for several parts."""


def scene_name(scenario: str, seed: int) -> str:
    """The folder name of a simulated scene: `<scenario>-s<seed>`."""
    return f"{scenario}-s{seed}"


def split_entries(name: str) -> dict[str, tuple[SceneSpec, ...]]:
    """The parts of split `name` (a SPLITS name, or "av16.3-sim" for its train and test parts)."""
    parts = FAMILY.get(name, (name,) if name in SPLITS else ())
    if not parts:
        raise ValueError(f"split: unknown {name!r}; expected one of {', '.join([*SPLITS, *FAMILY])}")
    return {part: SPLITS[part] for part in parts}
