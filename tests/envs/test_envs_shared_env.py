"""The shared two-player env: plain-task equivalence, the force, determinism, episode rules, errors."""

import copy
import pickle
import re
import subprocess
import sys
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import shimmy
from dm_control import suite
from gymnasium.envs.mujoco.inverted_pendulum_v5 import InvertedPendulumEnv

from sb3_uacer.envs import TASKS, AdversarialEnv, make_shared_env
from sb3_uacer.envs.mujoco_base import without_mujoco_warning

DM_CONTROL = [name for name, (entry, _) in TASKS.items() if entry.endswith("DMControlAdversarialEnv")]
GYM_MUJOCO = [name for name, (entry, _) in TASKS.items() if entry.endswith("GymMujocoAdversarialEnv")]
gym.register_envs(shimmy)


def _in_task_order(observation: dict) -> np.ndarray:
    return np.concatenate([np.ravel(value) for value in observation.values()]).astype(np.float32)


@pytest.mark.parametrize("name", DM_CONTROL)
def test_zero_adversary_reproduces_dm_control_and_shimmy(name, random_actions):
    """Same seed and actions: the observations (dm_control's order, float32) and rewards of the plain task."""
    kwargs = TASKS[name][1]
    env = make_shared_env(name)
    raw = suite.load(kwargs["domain"], kwargs["task"], task_kwargs={"random": 7})
    through_shimmy = gym.make(f"dm_control/{kwargs['domain']}-{kwargs['task']}-v0")
    observation, _ = env.reset(seed=7)
    assert observation.dtype == np.float32 and observation.shape == env.observation_space.shape
    np.testing.assert_array_equal(observation, _in_task_order(raw.reset().observation))
    np.testing.assert_array_equal(observation, _in_task_order(through_shimmy.reset(seed=7)[0]))
    no_force = np.zeros(env.adversary_action_space.shape, dtype=np.float32)
    for action in random_actions(env.protagonist_action_space, 40):
        observation, reward, terminated, truncated, _ = env.step(action, no_force)
        timestep = raw.step(action)
        shimmy_observation, shimmy_reward, *_ = through_shimmy.step(action)
        np.testing.assert_array_equal(observation, _in_task_order(timestep.observation))
        np.testing.assert_array_equal(observation, _in_task_order(shimmy_observation))
        assert reward == timestep.reward == shimmy_reward
        assert not terminated and not truncated


@pytest.mark.parametrize("name", [*GYM_MUJOCO, "Pendulum"])
def test_zero_adversary_reproduces_the_gymnasium_task(name, random_actions):
    kwargs = TASKS[name][1]
    env = make_shared_env(name)
    plain = gym.make(kwargs.get("gym_id", "Pendulum-v1"))
    observation, _ = env.reset(seed=3)
    np.testing.assert_array_equal(observation, plain.reset(seed=3)[0].astype(np.float32))
    no_force = np.zeros(env.adversary_action_space.shape)
    for action in random_actions(env.protagonist_action_space, 30):
        observation, reward, terminated, _, _ = env.step(action, no_force)
        plain_observation, plain_reward, plain_terminated, _, _ = plain.step(action)
        np.testing.assert_array_equal(observation, plain_observation.astype(np.float32))
        assert (reward, terminated) == (plain_reward, plain_terminated)
        if terminated:
            break


@pytest.mark.parametrize(("name", "protagonist_dim"), [("HopperHop", 4), ("Hopper", 3)])
def test_force_is_written_to_the_named_bodies_clipped_and_scaled(name, protagonist_dim):
    """The same rows on dm_control's and Gymnasium's hopper, held through the step's physics substeps."""
    env = make_shared_env(name, bodies=("foot", "torso"), max_force=3.0)
    env.reset(seed=0)
    model, data = env.model, env.data
    data.xfrc_applied[model.body("thigh").id] = 9.0  # a stale force elsewhere is cleared, as QARL does
    env.step(np.zeros(protagonist_dim), np.array([0.5, -0.25, 7.0, -np.finfo(np.float64).max]))
    expected = np.zeros((model.nbody, 6))
    expected[model.body("foot").id] = [1.5, 0.0, -0.75, 0.0, 0.0, 0.0]
    expected[model.body("torso").id] = [3.0, 0.0, -3.0, 0.0, 0.0, 0.0]  # 7 and -1.8e308 clipped to +-1
    np.testing.assert_array_equal(data.xfrc_applied, expected)


@pytest.mark.parametrize(("name", "protagonist_dim"), [("HopperHop", 4), ("Hopper", 3)])
@pytest.mark.parametrize("axes", [("x", "y", "z"), ("y", "x")])
def test_force_axes_choose_the_columns_of_each_bodys_force(name, protagonist_dim, axes):
    env = make_shared_env(name, bodies=("foot", "torso"), max_force=2.0, force_axes=axes)
    assert env.adversary_action_space.shape == (2 * len(axes),) and env.force_axes == axes
    env.reset(seed=0)
    action = np.arange(1, 2 * len(axes) + 1) / 10  # 0.1, 0.2, ...: one component per axis per body
    env.step(np.zeros(protagonist_dim), action)
    model, data = env.model, env.data
    for body, components in zip(("foot", "torso"), action.reshape(2, -1), strict=True):
        expected = np.zeros(6)
        expected[["xyz".index(axis) for axis in axes]] = 2.0 * components
        np.testing.assert_array_equal(data.xfrc_applied[model.body(body).id], expected)


@pytest.mark.parametrize("axes", [(), ("x", "x"), ("w",), "xz"])
def test_bad_force_axes_are_named(axes):
    with pytest.raises(
        ValueError,
        match=rf"^Hopper: force_axes must be a non-empty sequence of distinct axes out of \['x', 'y', 'z'\], "
        rf"got {re.escape(repr(axes))}$",
    ):
        make_shared_env("Hopper", force_axes=axes)


def test_force_accelerates_the_system_as_newton_says():
    """One control step (RK4, no contact) with a push f on the pole: qvel changes by dt M^-1 J_com^T f."""
    for adversary_action, force in (([1.0, 0.0], [2.0, 0.0, 0.0]), ([-0.5, 1.0], [-1.0, 0.0, 2.0])):
        pushed = make_shared_env("CartpoleSwingupSparse", max_force=2.0)
        free = make_shared_env("CartpoleSwingupSparse")
        pushed.reset(seed=1)
        free.reset(seed=1)
        model, data = pushed.model, pushed.data
        jacobian = np.zeros((3, model.nv))
        mujoco.mj_jacBodyCom(model, data, jacobian, None, model.body("pole_1").id)
        expected = np.zeros((1, model.nv))
        mujoco.mj_solveM(model, data, expected, (jacobian.T @ force).reshape(1, -1))
        pushed.step(np.zeros(1), np.array(adversary_action))
        free.step(np.zeros(1), np.zeros(2))
        change = data.qvel - free.data.qvel
        np.testing.assert_allclose(change, model.opt.timestep * expected[0], rtol=0.05)
        assert change[0] * force[0] > 0  # the cart follows the push along x


@pytest.mark.parametrize(
    ("action", "axis", "sign"), [((1, 0), 0, 1), ((-1, 0), 0, -1), ((0, 1), 2, 1), ((0, -1), 2, -1)]
)
def test_constant_force_moves_the_pushed_body_that_way(action, axis, sign):
    """Pushing the hopper's torso along world x or z moves it that way, and much more than along the other."""
    pushed = make_shared_env("HopperHop", bodies=("torso",), max_force=60.0)
    free = make_shared_env("HopperHop", bodies=("torso",))
    pushed.reset(seed=2)
    free.reset(seed=2)
    torso = pushed.model.body("torso").id
    for _ in range(10):
        pushed.step(np.zeros(4), np.array(action, dtype=np.float32))
        free.step(np.zeros(4), np.zeros(2))
    shift = pushed.data.xipos[torso] - free.data.xipos[torso]
    assert sign * shift[axis] > 0.02
    assert abs(shift[2 - axis]) < abs(shift[axis]) / 3


def test_no_force_leaks_into_the_next_episode(random_actions):
    env, fresh = make_shared_env("WalkerRun", max_force=50.0), make_shared_env("WalkerRun")
    env.reset(seed=0)
    env.step(np.zeros(6), np.ones(4))
    assert np.abs(env.data.xfrc_applied).max() == 50.0
    observation, _ = env.reset(seed=5)
    assert not env.data.xfrc_applied.any()
    np.testing.assert_array_equal(observation, fresh.reset(seed=5)[0])
    for action in random_actions(env.protagonist_action_space, 5):
        observation, reward, *_ = env.step(action, np.zeros(4))
        fresh_observation, fresh_reward, *_ = fresh.step(action, np.zeros(4))
        np.testing.assert_array_equal(observation, fresh_observation)
        assert reward == fresh_reward


@pytest.mark.parametrize("name", [*DM_CONTROL, "Hopper", "Pendulum"])
def test_same_seed_and_actions_give_the_same_trajectory(name, random_actions):
    first, second = make_shared_env(name), make_shared_env(name)
    protagonist = random_actions(first.protagonist_action_space, 25, seed=1)
    adversary = random_actions(first.adversary_action_space, 25, seed=2)

    def trajectory(env: AdversarialEnv) -> list:
        steps = [env.reset(seed=11)[0]]
        for protagonist_action, adversary_action in zip(protagonist, adversary, strict=True):
            observation, reward, terminated, truncated, _ = env.step(protagonist_action, adversary_action)
            steps += [observation, reward, terminated, truncated]
            if terminated:
                break
        return steps

    reference = trajectory(first)
    for replay in (trajectory(second), trajectory(first)):
        assert len(replay) == len(reference)
        for got, expected in zip(replay, reference, strict=True):
            np.testing.assert_array_equal(got, expected)


def test_horizon_truncates_and_then_requires_a_reset():
    env = make_shared_env("Pendulum", horizon=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1), np.zeros(1))[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]
    with pytest.raises(RuntimeError, match=r"Pendulum: call reset\(\) before step\(\)"):
        env.step(np.zeros(1), np.zeros(1))
    env.reset()
    assert env.step(np.zeros(1), np.zeros(1))[2:4] == (False, False)


def test_termination_of_the_task_is_kept():
    env = make_shared_env("Hopper")
    env.reset(seed=0)
    for _ in range(100):
        _, _, terminated, truncated, _ = env.step(np.ones(3), np.zeros(2))
        if terminated or truncated:
            break
    assert terminated and not truncated


def test_dm_control_episodes_end_at_the_horizon_or_where_the_task_says(monkeypatch):
    """dm_control's own 1000-step limit does not apply; a task's discount 0 ends it as terminal."""
    env = make_shared_env("CartpoleSwingupSparse", horizon=1001)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1), np.zeros(2))[2:4] for _ in range(1001)]
    assert set(flags[:1000]) == {(False, False)} and flags[-1] == (False, True)
    for discount, expected in ((0.0, (True, False)), (1.0, (False, True))):
        env.reset(seed=0)
        monkeypatch.setattr(env._task, "get_termination", lambda physics, discount=discount: discount)
        assert env.step(np.zeros(1), np.zeros(2))[2:4] == expected


def test_spaces_and_attributes_a_trainer_needs():
    env = make_shared_env("CheetahRun")
    assert env.task_name == "CheetahRun" and env.horizon == 500 and env.max_force == 1.0
    assert env.bodies == ("torso", "bfoot", "ffoot")  # the reference code's order
    assert env.protagonist_action_space == gym.spaces.Box(-1.0, 1.0, (6,), np.float32)
    assert env.adversary_action_space == gym.spaces.Box(-1.0, 1.0, (6,), np.float32)
    assert env.observation_space == gym.spaces.Box(-np.inf, np.inf, (17,), np.float32)
    assert env.action_space == gym.spaces.Tuple((env.protagonist_action_space, env.adversary_action_space))


@pytest.mark.parametrize("name", TASKS)
def test_render_fps_is_the_control_rate(name):
    env = make_shared_env(name)
    inner = env.unwrapped
    if hasattr(inner, "_dm_env"):
        step = inner._dm_env.control_timestep()
    else:
        step = (inner._pendulum if name == "Pendulum" else inner._task.unwrapped).dt
    assert env.metadata["render_fps"] == pytest.approx(1.0 / step)  # videos play in real time


@pytest.mark.parametrize(
    ("protagonist", "adversary", "message"),
    [
        (np.zeros(5), np.zeros(2), r"the protagonist action has shape \(5,\), expected \(6,\)"),
        (np.zeros((1, 6)), np.zeros(4), r"the protagonist action has shape \(1, 6\), expected \(6,\)"),
        (np.zeros(6), np.zeros(6), r"the adversary action has shape \(6,\), expected \(4,\)"),
        (
            np.full(6, np.nan),
            np.zeros(4),
            r"the protagonist action must be finite \(no NaN or inf\), got array\(\[nan",
        ),
        (
            np.zeros(6),
            [0.0, np.inf, 0.0, 0.0],
            r"the adversary action must be finite .* got array\(\[ 0., inf",
        ),
        (np.zeros(6), np.full(4, 1e300), None),  # finite but overflowing the fast check: clipped, no error
        (["a"] * 6, np.zeros(4), r"the protagonist action must be real numbers, got array\(\['a'"),
        (np.zeros(6), np.full(4, 1j), r"the adversary action must be real numbers, got array\(\[0.\+1.j"),
    ],
)
def test_bad_actions_raise_and_leave_the_episode_untouched(protagonist, adversary, message, random_actions):
    env, reference = make_shared_env("WalkerRun"), make_shared_env("WalkerRun")
    env.reset(seed=4)
    reference.reset(seed=4)
    if message is None:
        env.step(protagonist, adversary)
        reference.step(protagonist, np.ones(4))
    else:
        with pytest.raises(ValueError, match=rf"WalkerRun: {message}"):
            env.step(protagonist, adversary)
    action = random_actions(env.protagonist_action_space, 1)[0]
    np.testing.assert_array_equal(env.step(action, np.zeros(4))[0], reference.step(action, np.zeros(4))[0])


def test_step_before_reset_is_an_error():
    with pytest.raises(RuntimeError, match=r"CartpoleSwingupSparse: call reset\(\) before step\(\)"):
        make_shared_env("CartpoleSwingupSparse").step(np.zeros(1), np.zeros(2))


@pytest.mark.parametrize(
    ("overrides", "error", "message"),
    [
        (
            {"bodies": ("torso", "rightfoot")},
            ValueError,
            r"WalkerRun: unknown body 'rightfoot'; the body names are "
            r"\['world', 'torso', 'right_thigh', 'right_leg', 'right_foot', 'left_thigh', 'left_leg', 'left_foot'\]",
        ),
        (
            {"bodies": ()},
            ValueError,
            r"WalkerRun: bodies must be a non-empty sequence of body names, got \(\)",
        ),
        ({"bodies": "torso"}, ValueError, r"bodies must be a non-empty sequence of body names, got 'torso'"),
        ({"max_force": -1.0}, ValueError, r"WalkerRun: max_force must be a finite number >= 0, got -1.0"),
        ({"max_force": float("nan")}, ValueError, r"max_force must be a finite number >= 0, got nan"),
        ({"horizon": 0}, ValueError, r"WalkerRun: horizon must be an integer >= 1, got 0"),
        pytest.param(
            {"render_mode": "depth_array"},
            ValueError,
            r"WalkerRun: render_mode must be one of \['rgb_array'\] or None, got 'depth_array'",
            marks=pytest.mark.filterwarnings("ignore:.*is not in the possible render_modes"),
        ),
        pytest.param(
            {"render_mode": "human"},
            TypeError,
            r"WalkerRun: Gymnasium wrapped the two-player env in one-action wrappers",
            marks=pytest.mark.filterwarnings("ignore:.*HumanRendering wrapper"),
        ),
    ],
)
def test_bad_configuration_is_a_clear_error(overrides, error, message):
    with pytest.raises(error, match=message):
        make_shared_env("WalkerRun", **overrides)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"max_force": True}, r"^Pendulum: max_force must be a finite number >= 0, got True$"),
        ({"g": float("nan")}, r"^Pendulum: g must be a finite number, got nan$"),
        ({"g": "x"}, r"^Pendulum: g must be a finite number, got 'x'$"),
    ],
)
def test_bad_pendulum_settings_are_named(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_shared_env("Pendulum", **overrides)


@pytest.mark.parametrize(
    ("task", "overrides"), [("CartpoleSwingup", {"task": "balance"}), ("Hopper", {"gym_id": "Swimmer-v5"})]
)
def test_a_task_name_keeps_its_own_simulation(task, overrides):
    with pytest.raises(
        ValueError,
        match=rf"^{task}: {next(iter(overrides))} cannot be overridden, they pick the task's simulation "
        rf"\(another one would carry {task}'s name and robustness grid\): make another task's env in a factory",
    ):
        make_shared_env(task, **overrides)


def test_numpy_forces_are_numbers():
    assert make_shared_env("Pendulum", max_force=np.float32(0.25)).max_force == 0.25


def test_unknown_task_names_the_known_ones():
    with pytest.raises(
        ValueError, match=r"Unknown task 'WalkerWalk'; the tasks are \['CartpoleSwingupSparse', "
    ):
        make_shared_env("WalkerWalk")


def test_a_non_mujoco_gymnasium_id_is_refused():
    from sb3_uacer.envs.gym_mujoco_env import GymMujocoAdversarialEnv

    with pytest.raises(ValueError, match=r"'CartPole-v1' is not a Gymnasium MuJoCo task \(got CartPoleEnv\)"):
        GymMujocoAdversarialEnv("CartPole-v1", bodies=("pole",), max_force=1.0)


class DictObservationPendulum(InvertedPendulumEnv):
    """A Gymnasium MuJoCo task whose observations are a Dict, which the adversarial env cannot stack."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.observation_space = gym.spaces.Dict({"state": self.observation_space})


def test_a_mujoco_task_without_box_spaces_is_refused():
    from sb3_uacer.envs.gym_mujoco_env import GymMujocoAdversarialEnv

    gym.register("test/DictObservationPendulum-v0", entry_point=DictObservationPendulum)
    try:
        with pytest.raises(
            ValueError,
            match=r"'test/DictObservationPendulum-v0': the observation and action spaces must be Boxes, "
            r"got Dict\('state': Box\(",
        ):
            GymMujocoAdversarialEnv("test/DictObservationPendulum-v0", bodies=("pole",), max_force=1.0)
    finally:
        gym.registry.pop("test/DictObservationPendulum-v0")


def test_pendulum_disturbance_enters_the_dynamics_but_not_the_cost():
    env = make_shared_env("Pendulum", max_force=0.5)
    cos, sin, thdot = env.reset(seed=0)[0].astype(np.float64)
    th = np.arctan2(sin, cos)
    observation, reward, *_ = env.step(np.array([1.5], dtype=np.float32), np.array([-3.0]))
    torque = 1.5 - 0.5  # the adversary's -3 is clipped to -1, i.e. -0.5 N m
    new_thdot = thdot + (3 * 10.0 / 2 * np.sin(th) + 3.0 * torque) * 0.05
    new_th = th + new_thdot * 0.05
    np.testing.assert_allclose(observation, [np.cos(new_th), np.sin(new_th), new_thdot], rtol=1e-5)
    assert reward == pytest.approx(-(th**2 + 0.1 * thdot**2 + 0.001 * 1.5**2), rel=1e-5)


@pytest.mark.parametrize("name", ["WalkerRun", "Hopper", "HalfCheetah"])
@pytest.mark.parametrize("duplicate", ["deepcopy", "pickle"])
def test_a_copied_env_pushes_its_own_bodies(name, duplicate, random_actions):
    """A deep copy or an unpickled env applies the force to its own simulation, as the original does.

    (Gymnasium's MuJoCo tasks rebuild themselves when copied, so both are reset before stepping.)
    """
    original = make_shared_env(name)
    original.reset(seed=5)
    copied = copy.deepcopy(original) if duplicate == "deepcopy" else pickle.loads(pickle.dumps(original))
    unpushed = make_shared_env(name)
    for env in (original, copied, unpushed):
        env.reset(seed=5)
    push = np.ones(original.adversary_action_space.shape, dtype=np.float32)
    for action in random_actions(original.protagonist_action_space, 20):
        expected, *_ = original.step(action, push)
        observation, *_ = copied.step(action, push)
        np.testing.assert_array_equal(observation, expected)
        np.testing.assert_array_equal(copied.data.xfrc_applied, original.data.xfrc_applied)
        assert np.abs(copied.data.xfrc_applied).sum() > 0
        unpushed_observation, *_ = unpushed.step(action, np.zeros_like(push))
    assert not np.array_equal(unpushed_observation, expected)


def test_the_cheetahs_write_no_mujoco_log(tmp_path):
    """Building and copying the cheetahs leaves no MUJOCO_LOG.TXT in the working folder and prints nothing.

    Their models use MuJoCo's deprecated ``settotalmass``: without a handler MuJoCo appends the warning
    to that file on every build, with dm_control's handler absl prints it. A fresh process, since
    importing dm_control installs its handler for the whole process.
    """
    code = (
        "import copy, pickle\n"
        "from sb3_uacer.envs import make_shared_env\n"
        "env = make_shared_env('HalfCheetah')\n"
        "copy.deepcopy(env), pickle.loads(pickle.dumps(env))\n"
        "make_shared_env('CheetahRun')\n"
        "copy.deepcopy(env)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "settotalmass" not in result.stdout + result.stderr
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_other_mujoco_warnings_still_reach_a_handler():
    """Only the one message is dropped: others go to the handler that was set, else to Python's warnings."""
    previous = mujoco.get_mju_user_warning()
    received: list[str] = []
    try:
        mujoco.set_mju_user_warning(received.append)
        with without_mujoco_warning("settotalmass"):
            handler = mujoco.get_mju_user_warning()
            handler("compiler attribute 'settotalmass' is deprecated")
            handler("Nan, Inf or huge value in QACC")
        assert received == ["Nan, Inf or huge value in QACC"]
        assert mujoco.get_mju_user_warning() == received.append
        mujoco.set_mju_user_warning(None)
        with without_mujoco_warning("settotalmass"), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            mujoco.get_mju_user_warning()("Nan, Inf or huge value in QACC")
        assert [str(warning.message) for warning in caught] == ["MuJoCo: Nan, Inf or huge value in QACC"]
        assert mujoco.get_mju_user_warning() is None
    finally:
        mujoco.set_mju_user_warning(previous)
