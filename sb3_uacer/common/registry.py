"""Name-or-instance arguments (``aggregation="tdu"``, ``method="rarl"``), resolved with clear errors."""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable, Mapping
from typing import Any, TypeVar, cast

T = TypeVar("T")


def check_choice(what: str, value: Any, allowed: tuple[str, ...]) -> str:
    """``value`` if it is one of ``allowed``; else a ValueError naming it and what is allowed."""
    if value not in allowed:
        raise ValueError(f"{what} must be one of {', '.join(map(repr, allowed))}, got {value!r}")
    return value


def _an_instance_of(cls: type, example: str) -> str:
    """How to write an instance of ``cls``: ``example`` for an abstract class, ``X()``, or ``X(...)``
    where arguments are required."""
    if inspect.isabstract(cls):
        return example
    try:
        parameters = inspect.signature(cls).parameters.values()
    except (TypeError, ValueError):  # no signature to read
        return f"{cls.__name__}(...)"
    required = any(
        p.default is p.empty and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD) for p in parameters
    )
    return f"{cls.__name__}({'...' if required else ''})"


def resolve(
    value: str | T,
    base: type[Any],
    registry: Mapping[str, Callable[..., T]],
    what: str,
    example: str,
    **kwargs: Any,
) -> T:
    """``value`` itself if it is a ``base`` instance, else ``registry[value](**kwargs)``.

    Anything but a name or an instance is a TypeError naming what is allowed (a class says which
    instance to pass).

    :param base: the class of ``T`` (``type[Any]``, not ``type[T]``: mypy takes no abstract class there)
    :param what: the argument's name in error messages (``"aggregation"`` names ``aggregation_kwargs``)
    :param example: an instance of ``base`` as written in the messages, e.g. ``"Min()"``
    """
    kind = f"{'an' if base.__name__[0] in 'AEIOU' else 'a'} {base.__name__} instance"
    if isinstance(value, type) and issubclass(value, base):
        raise TypeError(
            f"{what} must be a name (str) or {kind}, got the class {value!r}: "
            f"pass an instance, e.g. {_an_instance_of(value, example)}"
        )
    if not isinstance(value, str | base):
        raise TypeError(
            f"{what} must be a name (str) or {kind} such as {example}, got {value!r}; "
            f"allowed names: {', '.join(sorted(registry))}"
        )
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


def class_path(obj: object) -> str:
    """``module:qualname`` of a class, or of an object's class: how checkpoints and records name them."""
    cls = obj if isinstance(obj, type) else type(obj)
    return f"{cls.__module__}:{cls.__qualname__}"


def import_class(path: str) -> Any:
    """The object (a class) that ``path``, ``module:qualname`` as :func:`class_path` writes it, names."""
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)
