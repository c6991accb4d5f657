"""Pendulum-v1 with a bounded disturbance torque: an adversarial task that trains in seconds.

The dynamics are Gymnasium's ``PendulumEnv.step`` with the adversary's torque ``d`` added to the
protagonist's (clipped) torque ``u`` in the angular acceleration; the cost still charges ``u`` only,
since ``d`` is not the protagonist's effort. With ``d = 0`` every observation and reward equals
Pendulum-v1's, bit for bit. Mass, length and gravity are physics parameters, so robustness
evaluation can be tested here without MuJoCo.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.envs.classic_control.pendulum import PendulumEnv, angle_normalize

from sb3_uacer.common.checks import is_number
from sb3_uacer.envs.core import AdversarialEnv, PhysicsParameter, Step

_PARAMETERS = ("mass", "length", "gravity")


class AdversarialPendulumEnv(AdversarialEnv):
    """Pendulum swing-up; the adversary adds a torque of at most ``max_force`` (N m).

    :param max_force: disturbance torque of an adversary action of +-1 (the protagonist's own limit is 2).
    :param horizon: control steps per episode before truncation (Pendulum-v1's limit is 200).
    :param g: gravity, as in Pendulum-v1.
    :param task_name: name reported in ``task_name`` and in error messages.
    :param render_mode: ``"rgb_array"`` (needs pygame) or None.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}
    """Its control rate (a step is 0.05 s), so that videos play in real time (Pendulum-v1 says 30)."""

    def __init__(
        self,
        max_force: float = 0.5,
        horizon: int = 200,
        g: float = 10.0,
        task_name: str = "Pendulum",
        render_mode: str | None = None,
    ) -> None:
        if not (is_number(g) and math.isfinite(g)):
            raise ValueError(f"{task_name}: g must be a finite number, got {g!r}")
        self._pendulum = PendulumEnv(render_mode=render_mode, g=g)
        action_space, observation_space = self._pendulum.action_space, self._pendulum.observation_space
        # Pendulum-v1's spaces are Boxes
        assert isinstance(action_space, spaces.Box) and isinstance(observation_space, spaces.Box)
        super().__init__(
            task_name=task_name,
            protagonist_action_space=action_space,
            observation_space=observation_space,
            adversary_dim=1,
            max_force=max_force,
            horizon=horizon,
            render_mode=render_mode,
        )
        # mass, length, gravity: the values step() uses, kept in an array so they can be perturbed in place.
        self._physics = np.array([self._pendulum.m, self._pendulum.l, self._pendulum.g], dtype=np.float64)
        self._disturbance = 0.0

    def physics_parameter(self, name: str) -> PhysicsParameter:
        """``"mass"`` and ``"length"`` (both > 0) or ``"gravity"`` of the pendulum."""
        if name not in _PARAMETERS:
            raise ValueError(
                f"{self.task_name}: unknown physics parameter {name!r}; use one of {list(_PARAMETERS)}"
            )
        index = _PARAMETERS.index(name)
        if name == "gravity":
            return PhysicsParameter(name, self._physics, (index,))
        return PhysicsParameter(name, self._physics, (index,), lower=0.0, lower_inclusive=False)

    def _apply_adversary(self, force: list[float]) -> None:
        self._disturbance = force[0]

    def _reset_task(self, seed: int | None, options: dict[str, Any] | None) -> tuple[np.ndarray, dict]:
        return self._pendulum.reset(seed=seed, options=options)

    def _step_task(self, protagonist_action: np.ndarray) -> Step:
        pendulum = self._pendulum
        th, thdot = pendulum.state
        # Python floats, as PendulumEnv uses, so float32 actions promote exactly as they do there.
        mass, length, g = (float(value) for value in self._physics)
        dt = pendulum.dt
        u = np.clip(protagonist_action, -pendulum.max_torque, pendulum.max_torque)[0]
        pendulum.last_u = u
        costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)
        torque = u + self._disturbance
        newthdot = thdot + (3 * g / (2 * length) * np.sin(th) + 3.0 / (mass * length**2) * torque) * dt
        newthdot = np.clip(newthdot, -pendulum.max_speed, pendulum.max_speed)
        newth = th + newthdot * dt
        pendulum.state = np.array([newth, newthdot])
        observation = np.array([np.cos(newth), np.sin(newth), newthdot], dtype=np.float32)
        return observation, float(-costs), False, False, {}

    def render(self) -> np.ndarray | None:
        """Pendulum-v1's RGB frame when ``render_mode == "rgb_array"``."""
        return self._pendulum.render() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self._pendulum.close()
