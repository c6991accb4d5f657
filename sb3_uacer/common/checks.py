"""Argument checks shared by the constructors and entry points."""

from __future__ import annotations

import numbers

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
