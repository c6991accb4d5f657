"""The configs that ship with the package, found from a source checkout and from an installed wheel.

In the repository they are ``zoo_configs/`` at its root; a wheel installs the same files as
``sb3_uacer/zoo_configs/``. So ``--config zoo_configs/adversarial/qarl_uacer.yml`` works in any folder:
a path that exists is taken as it is, any other is looked up among the shipped configs.
"""

from __future__ import annotations

import os
from pathlib import Path

PREFIX = "zoo_configs"


def shipped_configs() -> Path:
    """The folder of the shipped configs: the installed package's copy, else the checkout's ``zoo_configs/``."""
    installed = Path(__file__).parent / PREFIX
    return installed if installed.is_dir() else Path(__file__).parent.parent / PREFIX


def find_config(path: str | os.PathLike[str]) -> Path:
    """``path`` if it exists, else the shipped config it names (``zoo_configs/x.yml`` or ``x.yml``), else ``path``.

    A path that is neither is returned unchanged, so the caller's error names what the user typed.
    """
    path = Path(path)
    if path.exists():
        return path
    relative = Path(*path.parts[1:]) if path.parts[:1] == (PREFIX,) else path
    shipped = shipped_configs() / relative
    return shipped if shipped.is_file() else path
