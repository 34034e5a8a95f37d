"""JSON text that strict parsers accept, for every JSON file and printout stnet writes.

JSON has no NaN or infinity (Python's `json` would write bare ``NaN``, which other parsers reject): they
become ``null``. numpy scalars and arrays become numbers and lists, and anything else (paths, enums) its
string, as ``default=str`` would.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def plain(value: Any) -> Any:
    """`value` with non-finite floats as None, numpy values as Python ones, other objects as strings."""
    if isinstance(value, dict):
        return {k if isinstance(k, str) else str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, (np.ndarray, np.generic)):
        return plain(value.tolist())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, (str, int)):
        return value
    return str(value)


def to_json(value: Any, indent: int | None = None, sort_keys: bool = False) -> str:
    """Strict JSON text of `value` (see `plain`); never contains NaN or Infinity."""
    return json.dumps(plain(value), indent=indent, sort_keys=sort_keys, allow_nan=False)


def loads_strict(text: str) -> Any:
    """Parse JSON, refusing the non-standard NaN, Infinity and -Infinity."""
    def refuse(name: str) -> Any:
        raise ValueError(f"not strict JSON: {name} (JSON has no such number)")

    return json.loads(text, parse_constant=refuse)
