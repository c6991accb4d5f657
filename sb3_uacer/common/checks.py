"""Argument checks shared by the constructors and entry points."""

from __future__ import annotations

import numbers


def is_integer(value: object) -> bool:
    """Whether ``value`` is an int or a numpy integer (numpy integers are integers; bools are not)."""
    # numpy registers its integer types with numbers.Integral, but not np.bool_
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)
