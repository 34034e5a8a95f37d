"""The array contract: numpy in -> numpy out, torch in -> torch out.

Public functions and operators of `avgeom` accept numpy arrays, torch tensors or nested sequences. They
compute in torch, on the device of their tensor arguments, and return torch if ANY array argument
(positional or keyword, or an element of a tuple or list argument such as a box (lo, hi)) is a torch
tensor; numpy otherwise. Mixing numpy with a tensor that requires grad therefore returns torch with the
gradient. Functions without array arguments (`image_grid`, `box_grid`, `depth_list`) return torch.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np
import torch

F = TypeVar("F", bound=Callable[..., Any])

Array = TypeVar("Array", np.ndarray, torch.Tensor)
"""A numpy array or a torch tensor; a function typed ``(x: Array) -> Array`` returns the kind it is given."""

NumpyLike = np.ndarray | Sequence[Any] | float
"""What the contract turns into numpy results: numpy arrays, nested sequences of numbers, numbers."""

FLOAT_DTYPES = (torch.float32, torch.float64)


def as_tensor(x: Any, name: str, dtype: torch.dtype | None = None, device: torch.device | None = None) -> torch.Tensor:
    """Turn `x` into a floating-point tensor (on `device` if given); integer or list input becomes float64.

    Raises a ValueError naming `name` when `x` is not numeric.
    """
    if isinstance(x, torch.Tensor):
        t = x
    else:
        try:
            t = torch.as_tensor(np.asarray(x))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: expected a numeric array, got {type(x).__name__}") from exc
    if t.is_complex() or t.dtype == torch.bool:
        raise ValueError(f"{name}: expected real numbers, got dtype {t.dtype}")
    if dtype is None and t.dtype not in FLOAT_DTYPES:
        dtype = torch.float64
    return t.to(device=device, dtype=dtype)


def device_of(*values: Any) -> torch.device:
    """The device of the first torch tensor among `values` (elements of tuples and lists included); CPU
    when there is none."""
    for v in values:
        if isinstance(v, torch.Tensor):
            return v.device
        if isinstance(v, (tuple, list)):
            for e in v:
                if isinstance(e, torch.Tensor):
                    return e.device
    return torch.device("cpu")


def any_tensor(values: Any) -> bool:
    """True if any of `values` is a torch tensor or a tuple / list holding one."""
    return any(isinstance(v, torch.Tensor) or (isinstance(v, (tuple, list)) and any_tensor(v)) for v in values)


def _is_array(v: Any) -> bool:
    return isinstance(v, (torch.Tensor, np.ndarray, list, tuple))


def wants_numpy(args: Any, kwargs: dict[str, Any]) -> bool:
    """The contract's decision: numpy out if there is an array argument and none of them is a tensor."""
    values = [*args, *kwargs.values()]
    return any(_is_array(v) for v in values) and not any_tensor(values)


def returns_input_kind(fn: F) -> F:
    """Decorate a function of tensors so that it follows the array contract (see the module docstring).

    The wrapped function receives its array arguments unchanged (convert them with `as_tensor`) and returns
    a tensor, a tuple of tensors or a dataclass holding tensors; they become numpy when `wants_numpy`.
    """

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        out = fn(*args, **kwargs)
        return to_numpy(out) if wants_numpy(args, kwargs) else out

    return wrapper  # type: ignore[return-value]


def to_numpy(x: Any) -> Any:
    """Tensors, tuples of them and dataclasses holding them, as numpy (other values unchanged)."""
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    if isinstance(x, tuple):
        return tuple(to_numpy(o) for o in x)
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return dataclasses.replace(x, **{f.name: to_numpy(getattr(x, f.name))
                                         for f in dataclasses.fields(x) if f.init})
    return x
