"""Procedural textures: albedo (RGB in [0, 1]) of room surfaces, clothing, skin, hair and faces.

Room surfaces take 2D surface coordinates in metres (decorations: [0, 1]^2 across their rectangle);
body parts take the unit-sphere coordinates u (N, 3) of their ellipsoid, columns (forward, left, along).
"""

from __future__ import annotations

import functools

import numpy as np

from .body import MOUTH_ELEVATION, PARTS
from .scene import Appearance

EMISSIVE = frozenset({"window"})
"""Materials that shine by themselves (lit by the ambient level only, brighter)."""

FURNITURE_COLORS = {"table": (0.62, 0.45, 0.3), "chair": (0.16, 0.18, 0.24)}
"""Base colour of each furniture material."""


def value_noise(p: np.ndarray, seed: int) -> np.ndarray:
    """Smooth value noise in [0, 1] at 2D points `p` (N, 2): lattice values hashed from `seed`, blended
    with smoothstep weights."""
    i = np.floor(p).astype(np.int64)
    f = p - i
    w = f * f * (3 - 2 * f)
    v00, v10, v01, v11 = (_hash(i[:, 0] + dx, i[:, 1] + dy, seed) for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)))
    top = v00 + w[:, 0] * (v10 - v00)
    bottom = v01 + w[:, 0] * (v11 - v01)
    return top + w[:, 1] * (bottom - top)


def fbm(p: np.ndarray, seed: int, octaves: int = 4) -> np.ndarray:
    """Fractal value noise in [0, 1] at `p` (N, 2): octaves of doubling frequency and halving weight."""
    total = np.zeros(len(p))
    for o in range(octaves):
        total += 0.5**o * value_noise(p * 2.0**o, seed + 7919 * o)
    return total / (2 - 0.5 ** (octaves - 1))


def _hash(ix: np.ndarray, iy: np.ndarray, seed: int) -> np.ndarray:
    """A deterministic value in [0, 1) per integer lattice point."""
    h = (ix.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)) ^ (iy.astype(np.uint64) * np.uint64(0xC2B2AE3D27D4EB4F))
    h ^= np.uint64((seed * 0x165667B19E3779F9) & 0xFFFFFFFFFFFFFFFF)
    h ^= h >> np.uint64(29)
    h *= np.uint64(0xBF58476D1CE4E5B9)
    h ^= h >> np.uint64(32)
    return (h >> np.uint64(40)).astype(np.float64) / float(1 << 24)


# --- room surfaces --------------------------------------------------------------------------------------


def surface_albedo(material: str, q: np.ndarray, color: tuple, seed: int) -> np.ndarray:
    """Albedo (N, 3) of `material` at surface coordinates `q` (N, 2)."""
    c = np.asarray(color, dtype=float)
    if material == "wall":
        return c * (0.92 + 0.08 * fbm(q * 1.5, seed))[:, None]
    if material == "floor":
        return c * (0.7 + 0.45 * fbm(q * 7.0, seed, 3))[:, None]
    if material == "ceiling":
        grid = (np.abs(((q / 0.6) + 0.5) % 1.0 - 0.5) < 0.02).any(-1)
        return np.where(grid[:, None], 0.65, 0.9) * c
    if material == "table":
        grain = np.sin(2 * np.pi * (q[:, 0] * 14.0 + 1.2 * fbm(q * [1.0, 6.0], seed)))
        return c * (0.9 + 0.05 * grain + 0.08 * (fbm(q * [3.0, 40.0], seed + 1, 2) - 0.5))[:, None]
    if material == "chair":
        return c * (0.8 + 0.4 * fbm(q * 18.0, seed, 2))[:, None]
    if material == "whiteboard":
        ink = np.abs(fbm(q * [7.0, 3.0], seed) - 0.5) < 0.012
        return _framed(q, np.where(ink[:, None], [0.15, 0.2, 0.55], [0.93, 0.93, 0.9]), 0.03, [0.55, 0.55, 0.58])
    if material == "poster":
        cells = np.floor(q * [3.0, 4.0])
        pick = _hash(cells[:, 0].astype(np.int64), cells[:, 1].astype(np.int64), seed)[:, None]
        body = pick * c + (1 - pick) * np.array([0.95, 0.93, 0.85])
        return _framed(q, body, 0.05, [0.97, 0.97, 0.97])
    if material == "door":
        panel = (np.abs(((q * [2.0, 3.0]) % 1.0) - 0.5) > 0.42).any(-1)
        body = c * np.where(panel, 0.75, 1.0)[:, None]
        handle = np.hypot((q[:, 0] - 0.85) * 0.9, q[:, 1] - 0.48) < 0.035
        return np.where(handle[:, None], [0.75, 0.72, 0.6], body)
    if material == "window":
        sky = np.array([0.78, 0.86, 0.97]) - 0.15 * q[:, 1:2] * np.array([0.2, 0.1, 0.0])
        bars = np.abs(q[:, 0] - 0.5) < 0.015
        return _framed(q, np.where(bars[:, None], [0.85, 0.85, 0.85], sky), 0.04, [0.85, 0.85, 0.85])
    if material == "radiator":
        return c * (0.85 + 0.15 * np.sin(2 * np.pi * q[:, 0] * 25.0))[:, None]
    raise ValueError(f"material: unknown surface material {material!r}")


def _framed(q: np.ndarray, body: np.ndarray, width: float, frame: list[float]) -> np.ndarray:
    edge = (np.minimum(q, 1 - q) < width).any(-1)
    return np.where(edge[:, None], frame, body)


# --- people -----------------------------------------------------------------------------------------------


def person_albedo(part: np.ndarray, u: np.ndarray, look: Appearance, mouth_open: float) -> np.ndarray:
    """Albedo (N, 3) of a person's pixels: `part` (N,) indices into body.PARTS, `u` (N, 3) the unit-sphere
    coordinates on that part's ellipsoid."""
    kind = _part_kinds(look.long_sleeves)[part]
    out = np.empty((len(part), 3), np.float32)
    for k in np.flatnonzero(np.bincount(kind, minlength=len(KINDS))):
        on = kind == k
        name = KINDS[k]
        if name == "head":
            out[on] = face_albedo(u[on], look, mouth_open)
        elif name == "torso":
            out[on] = np.where(pattern_mask(u[on], look.pattern, look.pattern_scale)[:, None], look.top2, look.top)
        elif name == "bottom":
            out[on] = np.asarray(look.bottom, float) * (0.92 + 0.08 * u[on, 2:3])
        else:
            out[on] = {"skin": look.skin, "top": look.top, "shoe": look.shoes}[name]
    return out


KINDS = ("head", "torso", "top", "skin", "bottom", "shoe")
"""The materials of a body."""


@functools.cache
def _part_kinds(long_sleeves: bool) -> np.ndarray:
    """The material (index into KINDS) of each body part."""
    def kind(part: str) -> str:
        if part in ("head", "torso"):
            return part
        if part.startswith("upper_arm") or (part.startswith("forearm") and long_sleeves):
            return "top"
        if part.startswith(("neck", "forearm", "hand")):
            return "skin"
        return "shoe" if part.startswith("shoe") else "bottom"
    return np.array([KINDS.index(kind(p)) for p in PARTS])


def pattern_mask(u: np.ndarray, pattern: str, scale: float) -> np.ndarray:
    """Where the torso shows its second colour (N,) bool, from u's angle around and height along it."""
    around = np.arctan2(u[:, 1], u[:, 0])
    along = u[:, 2]
    n = max(1, round(scale))
    if pattern == "solid":
        return np.zeros(len(u), bool)
    if pattern == "hstripes":
        return np.sin(np.pi * n * along) > 0
    if pattern == "vstripes":
        return np.sin(n * around) > 0
    if pattern == "checks":
        return (np.sin(n * around) > 0) ^ (np.sin(0.5 * np.pi * n * along) > 0)
    if pattern == "dots":
        a, b = (n * around / np.pi) % 1.0 - 0.5, (n * along) % 1.0 - 0.5
        return a * a + b * b < 0.09
    raise ValueError(f"pattern: unknown clothing pattern {pattern!r}")


def face_albedo(u: np.ndarray, look: Appearance, mouth_open: float) -> np.ndarray:
    """Head albedo (N, 3): skin, hair above the hairline, eyes, brows, nose, ears and a mouth that opens
    with `mouth_open` in [0, 1]. Azimuth 0 is the face direction, so a turned head shows its side or
    its hair."""
    az = np.arctan2(u[:, 1], u[:, 0])
    el = np.arcsin(np.clip(u[:, 2], -1, 1))
    skin = np.asarray(look.skin, float)
    out = np.broadcast_to(skin, u.shape).copy()

    def ellipse(a0: float, e0: float, ra: float, re: float) -> np.ndarray:
        return ((az - a0) / ra) ** 2 + ((el - e0) / re) ** 2 < 1

    out[ellipse(0.0, -0.12, 0.07, 0.12)] = skin * 0.86  # nose
    ears = (np.abs(np.abs(az) - np.pi / 2) < 0.13) & (el > -0.2) & (el < 0.12)
    out[ears] = skin * 0.88
    for side in (-1.0, 1.0):
        out[ellipse(side * 0.34, 0.10, 0.11, 0.05)] = (0.93, 0.91, 0.88)
        out[ellipse(side * 0.34, 0.10, 0.04, 0.04)] = look.eyes
        out[ellipse(side * 0.34, 0.24, 0.13, 0.025)] = np.asarray(look.hair, float) * 0.9
        if look.glasses:
            r = np.hypot((az - side * 0.34) / 1.2, el - 0.10)
            out[(r > 0.11) & (r < 0.14)] = (0.08, 0.08, 0.09)
    lips = ellipse(0.0, MOUTH_ELEVATION, 0.26, 0.045 + 0.05 * mouth_open)
    if look.beard:
        out[(el < -0.22) & (np.abs(az) < 1.35) & ~lips] = np.asarray(look.hair, float) * 0.85
    out[lips] = skin * (0.82, 0.5, 0.5)
    if mouth_open > 0.05:
        out[ellipse(0.0, MOUTH_ELEVATION, 0.2, 0.045 * mouth_open)] = (0.22, 0.06, 0.06)
    hairline = look.hairline + (look.hair_back - look.hairline) * ((1 - np.cos(az)) / 2) ** 0.6
    hair = el > hairline
    shade = 0.85 + 0.15 * np.sin(45 * az + 12 * el)
    out[hair] = np.asarray(look.hair, float) * shade[hair, None]
    return out
