"""Checks of scalar arguments shared by the public functions (rates, speeds)."""

from __future__ import annotations

import math
from typing import Any


def check_rate(value: Any, name: str) -> float:
    """`value` as a float if it is a finite number > 0, else a ValueError naming `name` (a sample or lag
    rate in Hz, or the speed of sound `c` in m/s)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a finite number > 0, got {value!r}") from None
    if isinstance(value, bool) or not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
    return v
