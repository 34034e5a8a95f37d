"""Checks of configuration fields (a configuration may come from a file or a user): each returns the value
or raises ValueError naming the field (e.g. "STNetConfig.heads") and what was expected."""

from __future__ import annotations

import math
from typing import Any


def integer_field(value: Any, field: str, low: int, high: float = math.inf) -> int:
    """`value` if it is an int (not a bool) in [low, high]."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"{field}: expected an integer in [{low}, {high}], got {value!r}")
    return value


def real_field(value: Any, field: str, low: float, high: float = math.inf, ends: str = "[]") -> float:
    """`value` as float if it is a finite number inside the interval (`ends`: "[]", "[)", "(]" or "()")."""
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
    if ok:
        ok = (value >= low if ends[0] == "[" else value > low) and (value <= high if ends[1] == "]" else value < high)
    if not ok:
        raise ValueError(f"{field}: expected a finite number in {ends[0]}{low}, {high}{ends[1]}, got {value!r}")
    return float(value)
