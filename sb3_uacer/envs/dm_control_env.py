"""dm_control suite tasks as shared two-player environments.

dm_control is driven directly rather than through shimmy: shimmy's dict-of-arrays observation plus
Gymnasium's ``FlattenObservation`` cost a large share of a raw step (``benchmarks/env_throughput.md``).
A step makes the calls dm_control's ``Environment.step`` makes (the task's ``before_step``, the
physics substeps, ``after_step``, reward, observation, termination) without building its
``TimeStep`` or counting its own time limit: the horizon is the episode limit. That is a few
microseconds of a ~31 us cheetah step (raw dm_control, 2-core AMD EPYC, 2026-12-13:
``benchmarks/env_throughput.md``), the share the adversary, the checks and the flattening need.
The observation is the task's dict concatenated in its own order (shimmy's ``Dict`` space would sort
the keys), the layout QARL used; it is one ``np.concatenate`` into float32, which measured cheaper
than dm_control's ``flat_observation`` followed by a cast. Seeding matches shimmy's
``dm_control/...-v0`` environments: ``reset(seed=s)`` reseeds the task's ``RandomState`` with ``s``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces

from sb3_uacer.common.optional import missing_extra

try:
    from dm_control import suite
    from dm_control.rl import control
except ModuleNotFoundError as error:
    raise missing_extra(
        error, "dm-control", "The dm_control tasks (WalkerRun, CartpoleSwingupSparse, ...)"
    ) from error

from sb3_uacer.envs.core import Step
from sb3_uacer.envs.mujoco_base import (
    PLANAR_FORCE,
    MujocoAdversarialEnv,
    check_force_axes,
    without_mujoco_warning,
)

if TYPE_CHECKING:
    import mujoco


def _flatten(observation: Mapping[str, np.ndarray], ravel: bool) -> np.ndarray:
    """The observation's arrays end to end in float32; ``ravel`` only if one of them is not 1-D."""
    if ravel:
        return np.concatenate([value.ravel() for value in observation.values()], dtype=np.float32)
    return np.concatenate(tuple(observation.values()), dtype=np.float32)


class DMControlAdversarialEnv(MujocoAdversarialEnv):
    """A dm_control suite task (``suite.load(domain, task)``) with a force adversary on ``bodies``.

    :param domain: dm_control domain, e.g. ``"walker"``.
    :param task: the domain's task, e.g. ``"run"``.
    :param bodies: names of the bodies the adversary pushes (one action component per force axis each).
    :param max_force: force (N) that an adversary action of +-1 applies per component.
    :param horizon: control steps per episode before truncation (the only time limit: dm_control's own
        1000-step limit does not apply).
    :param task_name: name reported in ``task_name`` and in error messages.
    :param render_mode: ``"rgb_array"`` or None.
    :param render_kwargs: passed to ``physics.render`` (``height``, ``width``, ``camera_id``).
    :param force_axes: the world axes of each body's force (default x and z, the plane of the
        paper's tasks; ``("x", "y")`` for a task that moves on the ground plane, or all three).
    """

    def __init__(
        self,
        domain: str,
        task: str,
        bodies: Sequence[str],
        max_force: float,
        horizon: int = 500,
        task_name: str | None = None,
        render_mode: str | None = None,
        render_kwargs: Mapping[str, Any] | None = None,
        force_axes: Sequence[str] = PLANAR_FORCE,
    ) -> None:
        task_name = task_name or f"{domain}-{task}"
        force_axes = check_force_axes(task_name, force_axes)
        with without_mujoco_warning("settotalmass"):
            self._dm_env = suite.load(domain, task)
        physics = self._dm_env.physics
        observation_spec = self._dm_env.observation_spec().values()
        observation_size = sum(int(np.prod(spec.shape)) for spec in observation_spec)
        self._ravel = any(len(spec.shape) != 1 for spec in observation_spec)
        self._task = self._dm_env.task
        self._n_sub_steps = control.compute_n_steps(self._dm_env.control_timestep(), physics.timestep())
        action_spec = self._dm_env.action_spec()
        super().__init__(
            task_name=task_name,
            protagonist_action_space=spaces.Box(
                action_spec.minimum.astype(np.float32),
                action_spec.maximum.astype(np.float32),
                dtype=np.float32,
            ),
            observation_space=spaces.Box(-np.inf, np.inf, shape=(observation_size,), dtype=np.float32),
            adversary_dim=len(force_axes) * len(bodies),
            max_force=max_force,
            horizon=horizon,
            render_mode=render_mode,
        )
        self._physics = physics
        self._bind_bodies(bodies, force_axes)
        self._render_kwargs = dict(render_kwargs or {})
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self._dm_env.control_timestep())}

    @property
    def model(self) -> mujoco.MjModel:
        """The live MuJoCo model (what perturbations edit)."""
        return self._physics.model.ptr

    @property
    def data(self) -> mujoco.MjData:
        """The live MuJoCo simulation state."""
        return self._physics.data.ptr

    @property
    def physics(self) -> Any:
        """The dm_control ``Physics`` (for ``physics.named`` access)."""
        return self._physics

    def _reset_task(self, seed: int | None, options: dict[str, Any] | None) -> tuple[np.ndarray, dict]:
        if seed is not None:
            self._dm_env.task.random.seed(seed)
        return _flatten(self._dm_env.reset().observation, self._ravel), {}

    def _step_task(self, protagonist_action: np.ndarray) -> Step:
        task, physics = self._task, self._physics
        task.before_step(protagonist_action, physics)
        physics.step(self._n_sub_steps)
        task.after_step(physics)
        reward = float(task.get_reward(physics))
        observation = _flatten(task.get_observation(physics), self._ravel)
        # dm_control's episode end: a discount, 0 for a terminal state (None while the episode runs)
        discount = task.get_termination(physics)
        terminated = discount is not None and discount == 0.0
        return observation, reward, terminated, discount is not None and not terminated, {}

    def render(self) -> np.ndarray | None:
        """An RGB frame from ``physics.render`` when ``render_mode == "rgb_array"``."""
        if self.render_mode != "rgb_array":
            return None
        return self._physics.render(**self._render_kwargs)
