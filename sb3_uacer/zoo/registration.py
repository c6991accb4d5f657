"""Make ``uacer_sac`` one of the RL Baselines3 Zoo's algorithms.

rl_zoo3 has no plugin hook: ``train``, ``enjoy`` and the experiment manager look algorithms up
in the module-level dicts ``rl_zoo3.ALGOS`` and ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER``
(and ``HYPERPARAMS_CONVERTER`` where the installed zoo has it), so the entries are added to those
same dict objects in place, before the zoo parses its ``--algo`` choices.
"""

from __future__ import annotations

from typing import Any

import sb3_uacer.envs  # noqa: F401  (registers the sb3_uacer/... ids)
from sb3_uacer.common.optional import missing_extra
from sb3_uacer.uacer_sac import UACERSAC
from sb3_uacer.zoo.hyperparams_opt import convert_uacer_sac_params, sample_uacer_sac_params

try:
    import rl_zoo3
    import rl_zoo3.hyperparams_opt as zoo_hyperparams_opt
except ModuleNotFoundError as error:
    raise missing_extra(error, "zoo", "sb3_uacer.zoo (the RL Baselines3 Zoo integration)") from error

ALGO_NAME = "uacer_sac"
"""The name of UACERSAC in the zoo (``--algo uacer_sac``, ``logs/uacer_sac/...``)."""


def register() -> None:
    """Add ``uacer_sac`` to the zoo and register the env ids the configs use; calling it again is a no-op.

    Raises ``ValueError`` if the zoo already maps ``uacer_sac`` to something else, rather than
    silently replacing another package's entry.
    """
    # Imported here, after sb3_uacer.envs (a module import above) has picked a headless OpenGL
    # backend: shimmy imports dm_control, which reads the backend once, when it is first imported.
    try:
        import shimmy  # noqa: F401  (registers the dm_control/... ids)
    except ModuleNotFoundError as error:
        raise missing_extra(error, "zoo", "The zoo's dm_control/... env ids") from error

    _add(rl_zoo3.ALGOS, UACERSAC, "rl_zoo3.ALGOS")
    _add(zoo_hyperparams_opt.HYPERPARAMS_SAMPLER, sample_uacer_sac_params, "HYPERPARAMS_SAMPLER")
    converters = getattr(zoo_hyperparams_opt, "HYPERPARAMS_CONVERTER", None)
    if converters is not None:
        _add(converters, convert_uacer_sac_params, "HYPERPARAMS_CONVERTER")


def _add(table: dict[str, Any], value: Any, table_name: str) -> None:
    """Set ``table[ALGO_NAME]`` unless it holds something else, which is an error."""
    existing = table.setdefault(ALGO_NAME, value)
    if existing is not value:
        raise ValueError(f"{table_name}[{ALGO_NAME!r}] is already {existing!r}, not {value!r}")
