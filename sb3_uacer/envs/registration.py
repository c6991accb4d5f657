"""The task table and its Gymnasium ids; string entry points only, so registering imports no simulator.

For every task ``Name`` three ids exist:

- ``sb3_uacer/Name-v0``: the shared two-player env (:class:`~sb3_uacer.envs.core.AdversarialEnv`),
  made without Gymnasium's one-action wrappers because its ``step`` takes two actions;
- ``sb3_uacer/Name-Protagonist-v0`` and ``sb3_uacer/Name-Adversary-v0``: the single-agent views.

All accept the task's keyword overrides, e.g. ``gym.make("sb3_uacer/HopperHop-v0", bodies=("foot",))``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from sb3_uacer.envs.core import AdversarialEnv

NAMESPACE = "sb3_uacer"
_DM_CONTROL = "sb3_uacer.envs.dm_control_env:DMControlAdversarialEnv"
_GYM_MUJOCO = "sb3_uacer.envs.gym_mujoco_env:GymMujocoAdversarialEnv"
_PENDULUM = "sb3_uacer.envs.pendulum:AdversarialPendulumEnv"

# name -> (entry point, default keyword arguments). The dm_control rows are the UACER paper's Table II;
# the Gymnasium MuJoCo rows push the bodies the RARL paper names, with the 5 N of RARL's gym-adv code.
TASKS: dict[str, tuple[str, dict[str, Any]]] = {
    "CartpoleSwingupSparse": (
        _DM_CONTROL,
        {"domain": "cartpole", "task": "swingup_sparse", "bodies": ("pole_1",), "max_force": 0.005},
    ),
    "WalkerRun": (
        _DM_CONTROL,
        {"domain": "walker", "task": "run", "bodies": ("right_foot", "left_foot"), "max_force": 1.0},
    ),
    "HopperHop": (
        _DM_CONTROL,
        {"domain": "hopper", "task": "hop", "bodies": ("foot", "torso"), "max_force": 1.0},
    ),
    "CheetahRun": (
        _DM_CONTROL,
        {"domain": "cheetah", "task": "run", "bodies": ("torso", "bfoot", "ffoot"), "max_force": 1.0},
    ),
    # [choice] the dense-reward swing-up, for budgets at which the sparse one never sees a reward
    # (the small study of benchmarks/); the force and the robustness grid are cartpole's of Table II.
    "CartpoleSwingup": (
        _DM_CONTROL,
        {"domain": "cartpole", "task": "swingup", "bodies": ("pole_1",), "max_force": 0.005},
    ),
    "InvertedPendulum": (
        _GYM_MUJOCO,
        {"gym_id": "InvertedPendulum-v5", "bodies": ("pole",), "max_force": 5.0},
    ),
    "HalfCheetah": (
        _GYM_MUJOCO,
        {"gym_id": "HalfCheetah-v5", "bodies": ("torso", "bfoot", "ffoot"), "max_force": 5.0},
    ),
    "Hopper": (_GYM_MUJOCO, {"gym_id": "Hopper-v5", "bodies": ("foot",), "max_force": 5.0}),
    "Walker2d": (_GYM_MUJOCO, {"gym_id": "Walker2d-v5", "bodies": ("foot", "foot_left"), "max_force": 5.0}),
    "Pendulum": (_PENDULUM, {"max_force": 0.5}),
}
VIEW_ROLES = ("Protagonist", "Adversary")


def shared_env_id(task: str) -> str:
    """The id of ``task``'s shared env; ``task`` is a name of :data:`TASKS` or already such an id."""
    name = task.removeprefix(f"{NAMESPACE}/").removesuffix("-v0")
    if name not in TASKS:
        raise ValueError(f"Unknown task {task!r}; the tasks are {list(TASKS)}")
    return f"{NAMESPACE}/{name}-v0"


def view_id(task: str, role: str) -> str:
    """The id of ``task``'s ``"Protagonist"`` or ``"Adversary"`` view."""
    if role not in VIEW_ROLES:
        raise ValueError(f"Unknown view role {role!r}; the roles are {list(VIEW_ROLES)}")
    return shared_env_id(task).removesuffix("-v0") + f"-{role}-v0"


TASK_IDENTITY = ("domain", "task", "gym_id")
"""The arguments that pick a task's simulation: a task name keeps its own (its results carry the name)."""


def make_shared_env(task: str, /, **overrides: Any) -> AdversarialEnv:
    """A new shared env for ``task`` (a name of :data:`TASKS` or its id) with keyword ``overrides``."""
    env_id = shared_env_id(task)
    renamed = sorted(overrides.keys() & set(TASK_IDENTITY))
    if renamed:
        raise ValueError(
            f"{task}: {', '.join(renamed)} cannot be overridden, they pick the task's simulation (another "
            f"one would carry {task}'s name and robustness grid): make another task's env in a factory, "
            "e.g. lambda: DMControlAdversarialEnv(domain, task, bodies, max_force, task_name=...) or "
            "GymMujocoAdversarialEnv(gym_id, bodies, max_force, task_name=...), and pass it to the views"
        )
    env = gym.make(env_id, **overrides)
    if not isinstance(env, AdversarialEnv):
        raise TypeError(
            f"{task}: Gymnasium wrapped the two-player env in one-action wrappers ({env}); "
            "render_mode='human' and max_episode_steps need a view, the shared env renders 'rgb_array' only"
        )
    return env


def register_envs() -> None:
    """Register every task's three ids (idempotent: ids already registered are left alone)."""
    for name, (entry_point, kwargs) in TASKS.items():
        if f"{NAMESPACE}/{name}-v0" in gym.registry:
            continue
        gym.register(
            f"{NAMESPACE}/{name}-v0",
            entry_point=entry_point,
            kwargs={**kwargs, "task_name": name},
            disable_env_checker=True,
            order_enforce=False,
        )
        for role in VIEW_ROLES:
            gym.register(
                f"{NAMESPACE}/{name}-{role}-v0",
                entry_point=f"sb3_uacer.envs.views:{role}View",
                kwargs={"task": name},
            )
