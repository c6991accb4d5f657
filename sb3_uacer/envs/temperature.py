"""QARL's observation: the shared env's state with the episode's entropy temperature appended.

QARL draws one adversary temperature per episode and shows it to both agents, so the frozen
opponent inside a view must see it too: that is why the temperature lives in the shared env, not
in a single-agent wrapper. Evaluation and worst-case training use temperature 0.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_uacer.envs.core import AdversarialEnv, PhysicsParameter, Step


class TemperatureEnv(AdversarialEnv):
    """``env`` with one more observation component: the current episode's temperature (>= 0).

    ``schedule(temperatures)`` queues values that the next resets take one by one; once the queue
    is empty the last temperature stays. Everything else (force, physics, rendering) is ``env``'s.
    """

    def __init__(self, env: AdversarialEnv, temperature: float = 0.0) -> None:
        if not isinstance(env, AdversarialEnv):
            raise TypeError(
                f"TemperatureEnv wraps an adversary-enabled env (an AdversarialEnv, see sb3_uacer.envs), "
                f"got {type(env).__name__}"
            )
        low = np.append(env.observation_space.low, 0.0).astype(np.float32)
        high = np.append(env.observation_space.high, np.inf).astype(np.float32)
        super().__init__(
            task_name=env.task_name,
            protagonist_action_space=env.protagonist_action_space,
            observation_space=spaces.Box(low, high, dtype=np.float32),
            adversary_dim=env.adversary_action_space.shape[0],
            max_force=env.max_force,
            horizon=env.horizon,
            render_mode=env.render_mode,
        )
        self.env = env
        self.metadata = env.metadata  # render modes and fps: the task's
        self.temperature = self._check(temperature)
        self._queue: deque[float] = deque()

    def _check(self, temperature: float) -> float:
        value = float(temperature)
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(
                f"{self.task_name}: a temperature must be a finite number >= 0, got {temperature!r}"
            )
        return value

    def schedule(self, temperatures: Iterable[float]) -> None:
        """The temperatures of the next episodes, in order (checked before any is queued)."""
        self._queue = deque(self._check(value) for value in temperatures)

    def _augment(self, observation: np.ndarray) -> np.ndarray:
        return np.concatenate([observation, [self.temperature]], dtype=np.float32)

    def _reset_task(self, seed: int | None, options: dict[str, Any] | None) -> tuple[np.ndarray, dict]:
        if self._queue:
            self.temperature = self._queue.popleft()
        observation, info = self.env._reset_task(seed, options)
        return self._augment(observation), info

    def _step_task(self, protagonist_action: np.ndarray) -> Step:
        observation, reward, terminated, truncated, info = self.env._step_task(protagonist_action)
        return self._augment(observation), reward, terminated, truncated, info

    def _apply_adversary(self, force: list[float]) -> None:
        self.env._apply_adversary(force)

    def physics_parameter(self, name: str) -> PhysicsParameter:
        return self.env.physics_parameter(name)

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()
