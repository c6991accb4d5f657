"""Registered ids, their defaults and overrides, cheap registration, headless rendering."""

import importlib
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from sb3_uacer.envs import TASKS, AdversarialEnv, AdversaryView, ProtagonistView, shared_env_id, view_id
from sb3_uacer.envs._rendering import select_headless_gl

# The paper's Table II and this project's choices for the other tasks: (bodies, max force, horizon, obs dim).
DEFAULTS = {
    "CartpoleSwingupSparse": (("pole_1",), 0.005, 500, 5),
    "WalkerRun": (("right_foot", "left_foot"), 1.0, 500, 24),
    "HopperHop": (("foot", "torso"), 1.0, 500, 15),
    "CheetahRun": (("torso", "bfoot", "ffoot"), 1.0, 500, 17),
    "CartpoleSwingup": (("pole_1",), 0.005, 500, 5),
    "InvertedPendulum": (("pole",), 5.0, 1000, 4),
    "HalfCheetah": (("torso", "bfoot", "ffoot"), 5.0, 1000, 17),
    "Hopper": (("foot",), 5.0, 1000, 11),
    "Walker2d": (("foot", "foot_left"), 5.0, 1000, 17),
}


def test_registering_imports_no_simulator():
    code = (
        "import sys, sb3_uacer.envs, gymnasium as gym;"
        "assert 'sb3_uacer/WalkerRun-v0' in gym.registry;"
        "print(sorted(m for m in ('mujoco', 'dm_control', 'shimmy') if m in sys.modules))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


@pytest.mark.parametrize("name", list(DEFAULTS))
def test_each_task_has_its_defaults(name):
    bodies, max_force, horizon, observation_dim = DEFAULTS[name]
    env = gym.make(shared_env_id(name))
    assert isinstance(env, AdversarialEnv)  # bare: no one-action wrapper around a two-action step
    assert (env.bodies, env.max_force, env.horizon, env.task_name) == (bodies, max_force, horizon, name)
    assert env.observation_space.shape == (observation_dim,) and env.observation_space.dtype == np.float32
    assert env.adversary_action_space.shape == (2 * len(bodies),)


def test_pendulum_defaults():
    env = gym.make("sb3_uacer/Pendulum-v0")
    assert (env.max_force, env.horizon, env.adversary_action_space.shape) == (0.5, 200, (1,))


def test_all_ids_are_registered_and_make_the_right_classes():
    for name in TASKS:
        assert shared_env_id(name) == f"sb3_uacer/{name}-v0" == shared_env_id(f"sb3_uacer/{name}-v0")
        for role in ("Protagonist", "Adversary"):
            assert view_id(name, role) == f"sb3_uacer/{name}-{role}-v0" in gym.registry
    assert isinstance(gym.make("sb3_uacer/CheetahRun-Adversary-v0").unwrapped, AdversaryView)
    assert isinstance(gym.make("sb3_uacer/Hopper-Protagonist-v0").unwrapped, ProtagonistView)


def test_qarls_settings_are_one_override_away():
    cartpole = gym.make("sb3_uacer/CartpoleSwingupSparse-v0", max_force=2.0)
    hopper = gym.make("sb3_uacer/HopperHop-Protagonist-v0", bodies=("foot",)).unwrapped
    assert cartpole.max_force == 2.0
    assert hopper.shared_env.bodies == ("foot",) and hopper.shared_env.adversary_action_space.shape == (2,)


def test_overrides_reach_the_gymnasium_task_itself():
    env = gym.make("sb3_uacer/Hopper-v0", horizon=5, ctrl_cost_weight=0.0)
    env.reset(seed=0)
    reward = env.step(np.ones(3), np.zeros(2))[1]
    plain = gym.make("Hopper-v5", ctrl_cost_weight=0.0)
    plain.reset(seed=0)
    assert reward == plain.step(np.ones(3))[1]


@pytest.mark.parametrize(
    ("environ", "libraries", "expected"),
    [
        ({}, {"EGL": "libEGL.so.1", "OSMesa": "libOSMesa.so"}, "egl"),
        ({}, {"OSMesa": "libOSMesa.so"}, "osmesa"),
        ({}, {}, "disable"),
        ({"MUJOCO_GL": "glfw"}, {"EGL": "libEGL.so.1"}, "glfw"),
        ({"DISPLAY": ":0"}, {"EGL": "libEGL.so.1"}, None),
        ({"WAYLAND_DISPLAY": "wayland-0"}, {"EGL": "libEGL.so.1"}, None),
    ],
)
def test_headless_gl_backend_choice(monkeypatch, environ, libraries, expected):
    for variable in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(variable, raising=False)
    for variable, value in environ.items():
        monkeypatch.setenv(variable, value)
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setattr("ctypes.util.find_library", libraries.get)
    select_headless_gl()
    assert os.environ.get("MUJOCO_GL") == expected


def _require_opengl() -> None:
    """Skip unless the OpenGL backend that MuJoCo renderers will use can make a context here.

    Only this probe may skip: an error of the env's own rendering afterwards fails the test.
    """
    backend = os.environ.get("MUJOCO_GL", "glfw")
    if backend == "disable":  # select_headless_gl found neither EGL nor OSMesa
        pytest.skip("no OpenGL library (EGL or OSMesa) on this machine")
    try:
        context = importlib.import_module(f"mujoco.{backend}").GLContext(16, 16)
        context.make_current()
        context.free()
    except Exception as error:  # the library is missing or makes no context (no device, no display)
        pytest.skip(f"no working OpenGL backend (MUJOCO_GL={backend!r}): {error!r}")


def _frame(env: gym.Env) -> np.ndarray:
    _require_opengl()
    env.reset(seed=0)
    return env.render()


@pytest.mark.parametrize(
    ("name", "shape"), [("CartpoleSwingupSparse", (48, 64, 3)), ("Hopper", (480, 480, 3))]
)
def test_rgb_array_frames(name, shape):
    kwargs = {"render_kwargs": {"height": 48, "width": 64}} if name == "CartpoleSwingupSparse" else {}
    view = gym.make(view_id(name, "Protagonist"), render_mode="rgb_array", **kwargs)
    frame = _frame(view)
    assert frame.shape == shape and frame.dtype == np.uint8 and frame.any()
