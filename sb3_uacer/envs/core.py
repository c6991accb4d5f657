"""The shared two-player environment: one physics instance, a protagonist and a force adversary.

Backends (dm_control, Gymnasium MuJoCo, Pendulum) subclass :class:`AdversarialEnv` and provide four
hooks; everything both players see (spaces, validation, horizon, episode bookkeeping) lives here, so
the backends stay small and behave alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from sb3_uacer.common.checks import is_integer, is_number

Step = tuple[np.ndarray, float, bool, bool, dict[str, Any]]


def _check_shape(action: np.ndarray, shape: tuple[int, ...], who: str, task_name: str) -> None:
    if action.shape != shape:
        raise ValueError(
            f"{task_name}: the {who} action has shape {action.shape}, expected {shape}: got {action!r}"
        )


def _check_values(action: np.ndarray, who: str, task_name: str) -> None:
    try:
        finite = math.isfinite(sum(action.tolist()))
    except TypeError:
        raise ValueError(f"{task_name}: the {who} action must be real numbers, got {action!r}") from None
    if not finite and not np.isfinite(action).all():
        raise ValueError(f"{task_name}: the {who} action must be finite (no NaN or inf), got {action!r}")


def check_actions(
    protagonist_action: Any, adversary_action: Any, shapes: tuple[tuple[int, ...], ...], task_name: str
) -> tuple[np.ndarray, list]:
    """The protagonist's action as an array and the adversary's as Python numbers, or a ``ValueError``
    naming the bad one.

    Both are checked at once, on Python numbers, which measured cheaper than numpy's checks per step:
    the sum rejects non-numbers, and finiteness is tested on the sum (Python floats never emit numpy's
    overflow warnings). Only when that fails, which huge but finite values can also cause, is each
    action checked on its own, exactly, element by element.
    """
    protagonist_action = np.asarray(protagonist_action)
    adversary_action = np.asarray(adversary_action)
    if protagonist_action.shape != shapes[0] or adversary_action.shape != shapes[1]:
        _check_shape(protagonist_action, shapes[0], "protagonist", task_name)
        _check_shape(adversary_action, shapes[1], "adversary", task_name)
    adversary_values = adversary_action.tolist()
    try:
        finite = math.isfinite(sum(protagonist_action.tolist()) + sum(adversary_values))
    except TypeError:
        finite = False
    if not finite:
        _check_values(protagonist_action, "protagonist", task_name)
        _check_values(adversary_action, "adversary", task_name)
    return protagonist_action, adversary_values


@dataclass(frozen=True)
class PhysicsParameter:
    """A named group of physical values of one environment, and which values it may take.

    ``array[index]`` is the live storage (e.g. a MuJoCo model array), so setting it changes the
    simulation; ``on_change`` recomputes what the simulator derives from it.
    """

    name: str
    array: np.ndarray
    index: Any
    lower: float = -math.inf
    lower_inclusive: bool = True
    on_change: Callable[[], None] | None = None

    def get(self) -> np.ndarray:
        """A copy of the current values."""
        return np.array(self.array[self.index], dtype=np.float64)

    def check(self, values: npt.ArrayLike) -> np.ndarray:
        """Broadcast ``values`` to this parameter's shape, raising a ``ValueError`` if one is not allowed."""
        shape = self.get().shape
        try:
            values = np.broadcast_to(np.asarray(values, dtype=np.float64), shape)
        except (TypeError, ValueError):
            raise ValueError(
                f"physics parameter {self.name!r} takes a number or an array of shape {shape}, got {values!r}"
            ) from None
        if not np.isfinite(values).all():
            raise ValueError(f"physics parameter {self.name!r} must be finite, got {values}")
        too_low = values < self.lower if self.lower_inclusive else values <= self.lower
        if too_low.any():
            bound = ">=" if self.lower_inclusive else ">"
            raise ValueError(f"physics parameter {self.name!r} must be {bound} {self.lower:g}, got {values}")
        return values

    def set(self, values: npt.ArrayLike) -> None:
        """Check ``values`` and write them; a bad value raises and changes nothing."""
        self.write(self.check(values))

    def write(self, values: np.ndarray, update_derived: bool = True) -> None:
        """Write already checked (or previously read) values and, unless ``update_derived`` is False,
        update what the simulator derives from them (``update_derived=False`` is the reference
        perturbation protocol of :func:`~sb3_uacer.envs.perturb`)."""
        self.array[self.index] = values
        if update_derived and self.on_change is not None:
            self.on_change()


class AdversarialEnv(gym.Env[np.ndarray, tuple[np.ndarray, np.ndarray]]):
    """A task whose physics a second player perturbs: ``step(protagonist_action, adversary_action)``.

    The protagonist's action space is the task's own; the adversary's is a ``[-1, 1]`` Box that the
    backend scales by ``max_force`` (clipped per component, so out-of-range actions saturate). The
    reward is the protagonist's task reward ``r``; the adversary's is ``-r``. Episodes are truncated
    after ``horizon`` steps. Both players observe the same float32 vector.

    This is a Gymnasium ``Env`` for its seeding, spec and rendering machinery, but its ``step`` takes
    two actions, so one-action wrappers do not apply to it: single-agent code uses the views
    (:class:`~sb3_uacer.envs.views.ProtagonistView`, :class:`~sb3_uacer.envs.views.AdversaryView`).
    ``action_space`` is the joint ``Tuple`` of both players' spaces.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"]}
    observation_space: spaces.Box
    action_space: spaces.Tuple

    def __init__(
        self,
        task_name: str,
        protagonist_action_space: spaces.Box,
        observation_space: spaces.Box,
        adversary_dim: int,
        max_force: float,
        horizon: int,
        render_mode: str | None = None,
    ) -> None:
        if not (is_number(max_force) and math.isfinite(max_force) and max_force >= 0):
            raise ValueError(f"{task_name}: max_force must be a finite number >= 0, got {max_force!r}")
        if not (is_integer(horizon) and horizon >= 1):
            raise ValueError(f"{task_name}: horizon must be an integer >= 1, got {horizon!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"{task_name}: render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.task_name = task_name
        self.max_force = float(max_force)
        self.horizon = int(horizon)
        self.render_mode = render_mode
        self.protagonist_action_space = protagonist_action_space
        self.adversary_action_space = spaces.Box(-1.0, 1.0, shape=(adversary_dim,), dtype=np.float32)
        self.observation_space = observation_space
        self.action_space = spaces.Tuple((self.protagonist_action_space, self.adversary_action_space))
        if len(protagonist_action_space.shape) != 1:
            raise ValueError(
                f"{task_name}: the protagonist action space must be 1-D, got {protagonist_action_space}"
            )
        self._action_shapes = (protagonist_action_space.shape, self.adversary_action_space.shape)
        self._elapsed_steps = 0
        self._needs_reset = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        """Start an episode with no force applied."""
        super().reset(seed=seed)
        self._apply_adversary([0.0] * self._action_shapes[1][0])
        observation, info = self._reset_task(seed, options)
        self._elapsed_steps = 0
        self._needs_reset = False
        return observation, info

    def step(self, protagonist_action: np.ndarray, adversary_action: np.ndarray) -> Step:  # type: ignore[override]
        """Apply the adversary's force, advance the task by one control step, return the task reward.

        Both actions are checked before anything changes, so a bad action raises and leaves the episode
        exactly where it was.
        """
        if self._needs_reset:
            raise RuntimeError(f"{self.task_name}: call reset() before step() (and after an episode ends)")
        protagonist_action, adversary_values = check_actions(
            protagonist_action, adversary_action, self._action_shapes, self.task_name
        )
        # Clipped and scaled in Python: for a handful of components this beats three numpy calls, and the
        # force is exactly float(action) * max_force.
        limit = self.max_force
        force = [limit if v >= 1.0 else -limit if v <= -1.0 else v * limit for v in adversary_values]
        self._apply_adversary(force)
        observation, reward, terminated, truncated, info = self._step_task(protagonist_action)
        self._elapsed_steps += 1
        truncated = truncated or self._elapsed_steps >= self.horizon
        self._needs_reset = terminated or truncated
        return observation, reward, terminated, truncated, info

    def physics_parameter(self, name: str) -> PhysicsParameter:
        """The physical quantity called ``name`` (see the backend for the names it knows)."""
        raise NotImplementedError(
            f"{type(self).__name__} ({self.task_name}) defines no physical quantities to perturb: a "
            "subclass implements physics_parameter(name) for robustness grids and perturb()"
        )

    def _apply_adversary(self, force: list[float]) -> None:
        """Hold ``force`` (already clipped and scaled) on the task until the next call."""
        raise NotImplementedError

    def _reset_task(self, seed: int | None, options: dict[str, Any] | None) -> tuple[np.ndarray, dict]:
        raise NotImplementedError

    def _step_task(self, protagonist_action: np.ndarray) -> Step:
        raise NotImplementedError
