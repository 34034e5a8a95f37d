"""numpy in -> numpy out, torch in -> torch out.

Public functions of `avgeom` accept numpy arrays, torch tensors or nested sequences. They compute in
torch and hand the result back in the kind the caller gave: numpy if any array argument was numpy (or a
plain sequence), torch otherwise.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
import torch

F = TypeVar("F", bound=Callable[..., Any])

FLOAT_DTYPES = (torch.float32, torch.float64)


def as_tensor(x: Any, name: str, dtype: torch.dtype | None = None) -> torch.Tensor:
    """Turn `x` into a floating-point tensor; integer or list input becomes float64.

    Raises a ValueError naming `name` when `x` is not numeric.
    """
    if isinstance(x, torch.Tensor):
        t = x
    else:
        try:
            t = torch.as_tensor(np.asarray(x))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: expected a numeric array, got {type(x).__name__}") from exc
    if dtype is not None:
        return t.to(dtype)
    if t.dtype not in FLOAT_DTYPES:
        if t.is_complex() or t.dtype == torch.bool:
            raise ValueError(f"{name}: expected real numbers, got dtype {t.dtype}")
        t = t.to(torch.float64)
    return t


def returns_input_kind(fn: F) -> F:
    """Decorate a function of tensors so that numpy input gives numpy output.

    The wrapped function receives its array arguments unchanged (convert them with `as_tensor`) and
    returns a tensor or a tuple of tensors; they are converted to numpy when the first positional array
    argument (after `self`) is not a torch tensor.
    """

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        arrays = [a for a in args if isinstance(a, (torch.Tensor, np.ndarray, list, tuple))]
        to_numpy = bool(arrays) and not isinstance(arrays[0], torch.Tensor)
        out = fn(*args, **kwargs)
        if not to_numpy:
            return out
        if isinstance(out, tuple):
            return tuple(_to_numpy(o) for o in out)
        return _to_numpy(out)

    return wrapper  # type: ignore[return-value]


def _to_numpy(x: Any) -> Any:
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else x
