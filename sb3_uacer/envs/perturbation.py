"""Physics perturbation for robustness evaluation, and the robustness grids of the UACER/QARL protocol.

``with perturb(env, {"mass:torso": 5.0, "friction": 0.1}): ...`` sets the named values on the env's
live model, and on leaving the block (also by an exception) writes the saved values back exactly.
Setting a grid point touches a few model entries (and, on MuJoCo, ``mj_setConst``: 3-9 us on the
dm_control tasks, ~0.1 ms per point set and restored, on a 2-core AMD EPYC;
``benchmarks/sweep_throughput.md``), so a 121-point sweep runs on one env instance.

Two protocols (``PROTOCOLS``):

- ``"physical"`` (the default): after the edit MuJoCo's derived constants are recomputed
  (``mj_setConst``): subtree masses, inverse weights, ... follow a mass change, as a model compiled
  with that mass would have them;
- ``"reference"``: the edited entries alone are written (``body_mass``, ``geom_friction``), as the
  code the UACER and QARL papers' experiments ran on does (``change_first_metric`` in
  ``src/dm_control_extensions/suite/walker_two_players.py`` of AryamanReddi99/quantal-adversarial-rl).
  The derived constants keep their compiled values; the ``subtreelinvel`` speed sensors of walker,
  hopper and cheetah divide the momentum by the stale subtree mass, so the measured speed (and the
  reward) changes with the mass by a factor of M_new / M_nominal. Use it to set results beside the
  papers' robustness heat maps over the mass axis.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from sb3_uacer.envs.views import shared_env_of

PROTOCOLS = ("physical", "reference")
"""How a perturbation is written: with MuJoCo's derived constants recomputed, or the entries alone."""


def check_protocol(protocol: str) -> str:
    """``protocol`` if it is one of ``PROTOCOLS``, else a ``ValueError`` naming the choices."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {PROTOCOLS}, got {protocol!r}")
    return protocol


@contextmanager
def perturb(
    env: gym.Env, values: Mapping[str, npt.ArrayLike], relative: bool = False, protocol: str = "physical"
) -> Iterator[None]:
    """Set physics parameters of ``env`` (a shared env or a view) for the duration of the block.

    :param values: parameter name -> value (a number, or an array of the parameter's shape); names as the
        backend's ``physics_parameter`` documents
        (MuJoCo: ``"mass:<body>"``, ``"friction"``, ...; Pendulum: ``"mass"``, ``"length"``, ``"gravity"``).
    :param relative: values are factors of the current values instead of absolute values.
    :param protocol: ``"physical"`` (derived constants recomputed) or ``"reference"`` (the entries
        alone, as the papers' code); see the module docstring. Both restore the nominal model exactly.
    """
    update_derived = check_protocol(protocol) == "physical"
    shared_env = shared_env_of(env)
    parameters = [shared_env.physics_parameter(name) for name in values]
    saved = [parameter.get() for parameter in parameters]
    targets = [
        parameter.check(saved_values * value if relative else value)
        for parameter, saved_values, value in zip(parameters, saved, values.values(), strict=True)
    ]
    try:
        for parameter, target in zip(parameters, targets, strict=True):
            parameter.write(target, update_derived)
        yield
    finally:
        for parameter, saved_values in reversed(list(zip(parameters, saved, strict=True))):
            parameter.write(saved_values, update_derived)


@dataclass(frozen=True)
class RobustnessGrid:
    """Two physics parameters swept on a grid of absolute values (heat-map rows x columns)."""

    rows: str
    row_values: tuple[float, ...]
    columns: str
    column_values: tuple[float, ...]

    def __post_init__(self) -> None:
        if self.rows == self.columns:
            raise ValueError(f"a robustness grid varies two parameters, got {self.rows!r} on both axes")
        for name, values in ((self.rows, self.row_values), (self.columns, self.column_values)):
            if not values:
                raise ValueError(f"the robustness grid's {name!r} axis has no values")

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.row_values), len(self.column_values)

    def points(self) -> Iterator[tuple[tuple[int, int], dict[str, float]]]:
        """``((i, j), {rows: row_values[i], columns: column_values[j]})`` in row-major order."""
        for i, row_value in enumerate(self.row_values):
            for j, column_value in enumerate(self.column_values):
                yield (i, j), {self.rows: row_value, self.columns: column_value}


def _axis(start: float, stop: float, count: int = 11) -> tuple[float, ...]:
    return tuple(float(value) for value in np.linspace(start, stop, count))


# docs/reference.rst section 4 (QARL's protocol); the Pendulum grid is this project's choice, +-50% of nominal.
ROBUSTNESS_GRIDS: dict[str, RobustnessGrid] = {
    "CartpoleSwingupSparse": RobustnessGrid("mass:pole_1", _axis(0.05, 0.15), "mass:cart", _axis(0.5, 1.5)),
    "WalkerRun": RobustnessGrid("mass:torso", _axis(5.0, 15.0), "friction", _axis(0.1, 1.3)),
    "HopperHop": RobustnessGrid("mass:torso", _axis(1.0, 9.0), "friction", _axis(0.1, 1.9)),
    "CheetahRun": RobustnessGrid("mass:torso", _axis(3.0, 9.0), "friction", _axis(0.1, 1.9)),
    "CartpoleSwingup": RobustnessGrid("mass:pole_1", _axis(0.05, 0.15), "mass:cart", _axis(0.5, 1.5)),
    "Pendulum": RobustnessGrid("mass", _axis(0.5, 1.5), "length", _axis(0.5, 1.5)),
    # [choice] the Gymnasium MuJoCo tasks (no protocol in the paper): +-50% of the nominal mass
    # (InvertedPendulum pole 5.02 and cart 10.47, HalfCheetah torso 6.25, Hopper and Walker2d torso
    # 3.67) and a friction range around the nominal ground friction (HalfCheetah 0.4, others 0.9).
    "InvertedPendulum": RobustnessGrid("mass:pole", _axis(2.5, 7.5), "mass:cart", _axis(5.25, 15.75)),
    "HalfCheetah": RobustnessGrid("mass:torso", _axis(3.1, 9.4), "friction", _axis(0.1, 0.7)),
    "Hopper": RobustnessGrid("mass:torso", _axis(1.8, 5.5), "friction", _axis(0.1, 1.7)),
    "Walker2d": RobustnessGrid("mass:torso", _axis(1.8, 5.5), "friction", _axis(0.1, 1.7)),
}


def robustness_grid(task: str) -> RobustnessGrid:
    """The robustness grid of ``task`` (a task name such as ``"WalkerRun"``, or a shared env's ``task_name``)."""
    if task not in ROBUSTNESS_GRIDS:
        raise ValueError(
            f"No robustness grid for task {task!r}; grids exist for {list(ROBUSTNESS_GRIDS)}; for another "
            "task pass grid=RobustnessGrid(rows, row_values, columns, column_values) of its parameters"
        )
    return ROBUSTNESS_GRIDS[task]
