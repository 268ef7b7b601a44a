"""Argument checks shared by the ground-truth options records (messages name the argument)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, TypeVar

import numpy as np

__all__ = ["check_bool", "check_int", "check_positive", "check_sharpness", "coerce_record",
           "record_fields", "sums_to_one"]

_R = TypeVar("_R")


def check_int(name: str, value: Any, low: int) -> None:
    """Raise ``ValueError`` unless ``value`` is an integer (not a bool) ``>= low``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"`{name}` must be an integer >= {low}; got {value!r}")


def check_positive(name: str, value: Any) -> None:
    """Raise ``ValueError`` unless ``value`` is a finite real number ``> 0`` (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer) \
            or not (math.isfinite(value) and value > 0):
        raise ValueError(f"`{name}` must be a positive number; got {value!r}")


def sums_to_one(w: np.ndarray) -> bool:
    """Whether the probabilities ``w`` sum to 1 as ``np.isclose(w.sum(), 1)`` judges it
    (``|sum - 1| <= 1e-8 + 1e-5``), without its cost."""
    return abs(float(w.sum()) - 1.0) <= 1e-8 + 1e-5


def check_bool(name: str, value: Any) -> None:
    """Raise ``ValueError`` unless ``value`` is ``True`` or ``False``."""
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"`{name}` must be true or false; got {value!r}")


def check_sharpness(name: str, value: Any) -> tuple[float, ...]:
    """``value`` as a non-empty tuple of positive finite floats, or ``ValueError``."""
    try:
        out = tuple(float(k) for k in value)
    except (TypeError, ValueError):
        out = ()
    if not out or not all(math.isfinite(k) and k > 0 for k in out):
        raise ValueError(f"`{name}` must be a non-empty sequence of positive numbers; "
                         f"got {value!r}")
    return out


def record_fields(cls: type) -> list[str]:
    """The field names of the dataclass ``cls``, in order."""
    return [f.name for f in dataclasses.fields(cls)]


def coerce_record(cls: type[_R], value: Any, name: str) -> _R:
    """``value`` as a ``cls`` options record: an instance, a dict of fields, or None.

    ``name`` is the argument's name in the error messages (unknown keys, wrong type).
    """
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, dict):
        unknown = sorted(set(value) - set(record_fields(cls)))
        if unknown:
            raise ValueError(f"unknown {name} {unknown}; expected some of "
                             f"{record_fields(cls)}")
        return cls(**value)
    raise ValueError(f"`{name}` must be a {cls.__name__}, a dict or None; got {value!r}")
