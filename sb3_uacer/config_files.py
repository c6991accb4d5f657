"""The configs that ship with the package, found from a source checkout and from an installed wheel.

In the repository they are ``zoo_configs/`` at its root; a wheel installs the same files as
``sb3_uacer/zoo_configs/``. So ``--config zoo_configs/adversarial/qarl_uacer.yml`` works in any folder:
a path that exists is taken as it is, any other is looked up among the shipped configs.

Our YAML files (the configs, the study files, ``-params`` values) are read with :class:`ConfigLoader`:
``yaml.safe_load``'s loader that also refuses a key given twice in one mapping, which PyYAML would
silently resolve to the last value.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

PREFIX = "zoo_configs"
MERGE_TAG = "tag:yaml.org,2002:merge"
"""The tag of YAML's merge key (``<<: *anchor``), which may appear beside keys that override it."""


class DuplicateKeyError(yaml.YAMLError):
    """A mapping that gives one key twice: named with both lines (1-based)."""

    def __init__(self, key: str, line: int, first_line: int) -> None:
        super().__init__(key, line, first_line)
        self.key, self.line, self.first_line = key, line, first_line

    def __str__(self) -> str:
        return (
            f"duplicate key {self.key!r} (line {self.line}): it is already given on line {self.first_line} "
            "of the same mapping; give each key once"
        )


class ConfigLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` (no Python objects) that raises :class:`DuplicateKeyError` on a repeated key.

    Keys are compared as written (with their resolved tags), before a merge key's mapping is merged in,
    so a key that overrides one of ``<<: *anchor`` is no duplicate.
    """

    def compose_mapping_node(self, anchor: Any) -> yaml.MappingNode:
        node = super().compose_mapping_node(anchor)
        lines: dict[tuple[str, str], int] = {}
        for key, _ in node.value:
            if not isinstance(key, yaml.ScalarNode) or key.tag == MERGE_TAG:
                continue
            line = key.start_mark.line + 1
            if (key.tag, key.value) in lines:
                raise DuplicateKeyError(key.value, line, lines[key.tag, key.value])
            lines[key.tag, key.value] = line
        return node


def read_yaml(path: str | os.PathLike[str]) -> Any:
    """The document of the YAML file ``path``, read with :class:`ConfigLoader` (None for an empty file).

    An OSError, or a ``yaml.YAMLError`` whose text is one line that names the file (not
    ``<unicode string>``) and the line.
    """
    with open(path, "rb") as stream:  # bytes: PyYAML detects the encoding, and names the file in errors
        try:
            return yaml.load(stream, Loader=ConfigLoader)  # ConfigLoader is a SafeLoader
        except DuplicateKeyError:
            raise
        except yaml.YAMLError as error:
            raise yaml.YAMLError(" ".join(str(error).split())) from None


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
