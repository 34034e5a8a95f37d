"""Synthetic audio-visual scenes with exact ground truth on a calibrated rig (`stnet simulate`).

    scene = make_scene("mot-cross", seed=3)          # the 3D scene: room, people, tracks, speech
    path = simulate("mot-cross", 3, "data/sim")      # render, hear, and write it in the AV16.3 layout

Modules: scene (what the world holds), motion (smooth tracks), activity (who speaks when), staging
and scenarios (the scenario library), body (people as ellipsoids), geometry (ray casting), textures,
render (cameras with lens distortion), truth (ground truth), labels (per-frame condition labels),
voice (dry speech), audio (room acoustics), pipeline (simulate end to end), splits (the av16.3-sim
benchmark), cli (`stnet simulate`).
"""

from .labels import ConditionLabels, read_conditions
from .pipeline import simulate, simulate_split
from .scenarios import SCENARIOS, make_scene
from .splits import SPLITS

__all__ = ["SCENARIOS", "SPLITS", "ConditionLabels", "make_scene", "read_conditions", "simulate", "simulate_split"]
