"""Argument checks shared by the constructors and entry points."""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np


def is_integer(value: object) -> bool:
    """Whether ``value`` is an int or a numpy integer (numpy integers are integers; bools are not)."""
    # numpy registers its integer types with numbers.Integral, but not np.bool_
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def is_number(value: object) -> bool:
    """Whether ``value`` is a real number, numpy's too (bools are not numbers here)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_count(name: str, value: int, minimum: int = 1) -> int:
    """``value`` as a Python int if it is an integer >= ``minimum``, else a ValueError naming it."""
    if not is_integer(value) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_bool(name: str, value: bool) -> bool:
    """``value`` as a Python bool if it is one (numpy's too), else a ValueError naming it: a flag given
    as ``"no"`` is truthy, so it is refused rather than read as True."""
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_kwargs(name: str, value: Mapping[str, Any] | None) -> dict[str, Any]:
    """``value`` as a dict of keyword arguments (``{}`` for None) if it is a mapping with str keys, else a
    TypeError naming it (``**value`` would fail with one that does not)."""
    if value is None:
        return {}
    if not (isinstance(value, Mapping) and all(isinstance(key, str) for key in value)):
        raise TypeError(
            f"{name} must be a mapping (dict) of keyword arguments (str keys) or None, got {value!r}"
        )
    return dict(value)


def check_schedule(name: str, value: float | Callable[[float], float]) -> float | Callable[[float], float]:
    """``value`` if it is an int, a float or a callable (a schedule of the progress remaining), another
    real number (numpy's ``float32``, ``int64``, which SB3's ``FloatSchedule`` refuses with an assert) as
    a Python float, else a ValueError naming it; a bool is refused (``FloatSchedule`` reads True as 1.0)."""
    if (isinstance(value, int | float) and not isinstance(value, bool)) or callable(value):
        return value
    if is_number(value):
        return float(value)
    raise ValueError(f"{name} must be a number or a schedule (callable), got {value!r}")
