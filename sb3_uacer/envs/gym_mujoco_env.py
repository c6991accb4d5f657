"""Gymnasium's MuJoCo tasks (the ones RARL used) as shared two-player environments."""

from __future__ import annotations

import pickle
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_uacer.common.optional import missing_extra

try:
    import mujoco  # first: gymnasium's own error for it names gymnasium's extra, not ours
    from gymnasium.envs.mujoco import MujocoEnv
except ModuleNotFoundError as error:
    raise missing_extra(error, "mujoco", "The Gymnasium MuJoCo tasks (Hopper, Walker2d, ...)") from error

from sb3_uacer.envs.core import Step
from sb3_uacer.envs.mujoco_base import (
    PLANAR_FORCE,
    MujocoAdversarialEnv,
    check_force_axes,
    without_mujoco_warning,
)


class GymMujocoAdversarialEnv(MujocoAdversarialEnv):
    """A Gymnasium MuJoCo task (e.g. ``Hopper-v5``) with a force adversary on ``bodies``.

    The task keeps its own termination (e.g. Hopper falling); its ``TimeLimit`` is replaced by
    ``horizon``. Observations are cast to float32 like the dm_control tasks'.

    :param gym_id: the Gymnasium id of the task.
    :param bodies: names of the bodies the adversary pushes (one action component per force axis each).
    :param max_force: force (N) that an adversary action of +-1 applies per component.
    :param horizon: control steps per episode before truncation.
    :param task_name: name reported in ``task_name`` and in error messages.
    :param render_mode: ``"rgb_array"`` or None.
    :param force_axes: the world axes of each body's force (default x and z, the plane of RARL's
        tasks; ``("x", "y")`` for a task that moves on the ground plane, or all three).
    :param task_kwargs: keyword arguments of the Gymnasium task itself (e.g. ``ctrl_cost_weight``).
    """

    def __init__(
        self,
        gym_id: str,
        bodies: Sequence[str],
        max_force: float,
        horizon: int = 1000,
        task_name: str | None = None,
        render_mode: str | None = None,
        force_axes: Sequence[str] = PLANAR_FORCE,
        **task_kwargs: Any,
    ) -> None:
        task_name = task_name or gym_id
        force_axes = check_force_axes(task_name, force_axes)
        with without_mujoco_warning("settotalmass"):
            task = gym.make(
                gym_id, render_mode=render_mode, disable_env_checker=True, **task_kwargs
            ).unwrapped
        if not isinstance(task, MujocoEnv):
            raise ValueError(f"{gym_id!r} is not a Gymnasium MuJoCo task (got {type(task).__name__})")
        if not (isinstance(task.observation_space, spaces.Box) and isinstance(task.action_space, spaces.Box)):
            raise ValueError(
                f"{gym_id!r}: the observation and action spaces must be Boxes, got "
                f"{task.observation_space} and {task.action_space}"
            )
        self._task = task
        low, high = task.observation_space.low, task.observation_space.high
        super().__init__(
            task_name=task_name,
            protagonist_action_space=task.action_space,
            observation_space=spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32),
            adversary_dim=len(force_axes) * len(bodies),
            max_force=max_force,
            horizon=horizon,
            render_mode=render_mode,
        )
        self._bind_bodies(bodies, force_axes)
        self.metadata = {**self.metadata, "render_fps": task.metadata["render_fps"]}

    @property
    def model(self) -> mujoco.MjModel:
        """The live MuJoCo model (what perturbations edit)."""
        return self._task.model

    @property
    def data(self) -> mujoco.MjData:
        """The live MuJoCo simulation state."""
        return self._task.data

    def __getstate__(self) -> dict[str, Any]:
        # The task pickles as its constructor's arguments (Gymnasium's EzPickle) and compiles its
        # model again when loaded: that happens in __setstate__, where its warning is dropped too.
        return {**self.__dict__, "_task": pickle.dumps(self._task)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        with without_mujoco_warning("settotalmass"):
            task = pickle.loads(state["_task"])
        self.__dict__.update({**state, "_task": task})

    def _reset_task(self, seed: int | None, options: dict[str, Any] | None) -> tuple[np.ndarray, dict]:
        observation, info = self._task.reset(seed=seed, options=options)
        return observation.astype(np.float32), info

    def _step_task(self, protagonist_action: np.ndarray) -> Step:
        observation, reward, terminated, truncated, info = self._task.step(protagonist_action)
        return observation.astype(np.float32), float(reward), bool(terminated), bool(truncated), info

    def render(self) -> np.ndarray | None:
        """An RGB frame from the task's MuJoCo renderer when ``render_mode == "rgb_array"``."""
        return self._task.render() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self._task.close()
