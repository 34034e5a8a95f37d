"""The published benchmark split `av16.3-sim`: scenes on the AV16.3 rig that later work trains and
evaluates on. Entries are (scenario, seed, duration in seconds); with the defaults of `simulate`
(RT60 0.4 s, SNR 30 dB, procedural voices, JPEG frames) a seed always gives the same bytes.

train: 12 sequences, 186 s (4650 frames per camera); test: 6 sequences, 60 s (1500 frames per camera).
"""

from __future__ import annotations

SPLITS: dict[str, tuple[tuple[str, int, float], ...]] = {
    "av16.3-sim:train": (
        ("sot-sit", 1101, 15.0), ("sot-sit", 1102, 12.0),
        ("sot-walk", 1103, 20.0), ("sot-walk", 1104, 15.0),
        ("sot2-silent-second", 1105, 15.0), ("sot2-silent-second", 1106, 12.0),
        ("mot-sit", 1107, 15.0), ("mot-cross", 1108, 15.0), ("mot-cross", 1109, 12.0),
        ("mot-occlude", 1110, 15.0), ("mot-occlude", 1111, 20.0), ("mot-three", 1112, 20.0),
    ),
    "av16.3-sim:test": (
        ("sot-sit", 2101, 10.0), ("sot-walk", 2102, 10.0), ("sot2-silent-second", 2103, 10.0),
        ("mot-cross", 2104, 10.0), ("mot-occlude", 2105, 10.0), ("mot-three", 2106, 10.0),
    ),
}
"""Split name -> its scenes."""


def scene_name(scenario: str, seed: int) -> str:
    """The folder name of a simulated scene: `<scenario>-s<seed>`."""
    return f"{scenario}-s{seed}"


def split_entries(name: str) -> dict[str, tuple[tuple[str, int, float], ...]]:
    """The parts of split `name`: "av16.3-sim:train", "av16.3-sim:test", or "av16.3-sim" for both."""
    parts = {k: v for k, v in SPLITS.items() if k == name or k.split(":")[0] == name}
    if not parts:
        raise ValueError(f"split: unknown {name!r}; expected one of {', '.join(SPLITS)} or 'av16.3-sim'")
    return parts
