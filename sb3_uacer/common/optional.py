"""Optional dependencies: imported where they are used, with an error that names the extra to install.

Usage, at the top of the module that needs the dependency::

    try:
        from matplotlib.figure import Figure
    except ModuleNotFoundError as error:
        raise missing_extra(error, "plots", "The figures") from error
"""

from __future__ import annotations


def missing_extra(error: ModuleNotFoundError, extra: str, purpose: str) -> ModuleNotFoundError:
    """The error to raise instead of ``error``: ``purpose`` needs a module that ``sb3-uacer[extra]`` installs."""
    package = (error.name or "a module").partition(".")[0]
    return ModuleNotFoundError(
        f"{purpose} need {package}, which is not installed: pip install 'sb3-uacer[{extra}]'", name=package
    )
