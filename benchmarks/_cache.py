"""Recorded inputs of the tuning scripts (`tune_depth`, `tune_fusion`): made once, then read back."""

from __future__ import annotations

import pickle
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from stnet.atomic import atomic_path

T = TypeVar("T")


def cached(path: Path, make: Callable[..., T], *args: Any) -> T:
    """The object pickled at `path`, else `make(*args)` pickled there (atomically: an interrupted run leaves no
    partial file). Pickles run code when read: point the cache only at files these scripts wrote."""
    if path.is_file():
        return pickle.loads(path.read_bytes())
    value = make(*args)
    with atomic_path(path) as tmp:
        tmp.write_bytes(pickle.dumps(value))
    return value
