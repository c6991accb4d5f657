"""Name-or-instance arguments (``aggregation="tdu"``, ``method="rarl"``), resolved with clear errors."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, TypeVar, cast

T = TypeVar("T")


def check_choice(what: str, value: Any, allowed: tuple[str, ...]) -> str:
    """``value`` if it is one of ``allowed``; else a ValueError naming it and what is allowed."""
    if value not in allowed:
        raise ValueError(f"{what} must be one of {', '.join(map(repr, allowed))}, got {value!r}")
    return value


def resolve(
    value: str | T, base: type[Any], registry: Mapping[str, Callable[..., T]], what: str, **kwargs: Any
) -> T:
    """``value`` itself if it is a ``base`` instance, else ``registry[value](**kwargs)``.

    :param base: the class of ``T`` (``type[Any]``, not ``type[T]``: mypy takes no abstract class there)
    :param what: the argument's name in error messages (``"aggregation"`` names ``aggregation_kwargs``)
    """
    if isinstance(value, base):
        if kwargs:
            raise ValueError(
                f"{what}_kwargs {kwargs} given with the {what} instance {value!r}, which has its own"
            )
        return value
    if value not in registry:
        raise ValueError(f"unknown {what} {value!r}; allowed: {', '.join(sorted(registry))}")
    try:
        return registry[cast(str, value)](**kwargs)  # a key of registry, so a name
    except TypeError as error:
        raise ValueError(f"bad {what}_kwargs {kwargs} for {what} {value!r}: {error}") from None
