"""The single-agent views: rewards, frozen opponents, SB3 compatibility and wiring."""

from unittest import mock

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from stable_baselines3 import SAC
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_uacer.envs import TASKS, AdversaryView, ProtagonistView, make_shared_env, view_id
from sb3_uacer.envs.pendulum import AdversarialPendulumEnv
from sb3_uacer.envs.temperature import TemperatureEnv


class RecordingPolicy:
    """A frozen policy that remembers what it saw and answers with scripted actions."""

    def __init__(self, actions: list[np.ndarray]) -> None:
        self.actions = actions
        self.observations: list[np.ndarray] = []

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        self.observations.append(observation.copy())
        return self.actions[len(self.observations) - 1]


def test_views_play_the_shared_game_with_opposite_rewards(random_actions):
    """Both views, scripted the same way, reproduce the shared env; the adversary is paid -r."""
    shared = make_shared_env("WalkerRun")
    protagonist_actions = random_actions(shared.protagonist_action_space, 20, seed=1)
    adversary_actions = random_actions(shared.adversary_action_space, 20, seed=2)
    adversary_opponent, protagonist_opponent = (
        RecordingPolicy(adversary_actions),
        RecordingPolicy(protagonist_actions),
    )
    protagonist_view = ProtagonistView("WalkerRun", opponent=adversary_opponent)
    adversary_view = AdversaryView("WalkerRun", opponent=protagonist_opponent)
    observations = [shared.reset(seed=9)[0]]
    np.testing.assert_array_equal(protagonist_view.reset(seed=9)[0], observations[0])
    np.testing.assert_array_equal(adversary_view.reset(seed=9)[0], observations[0])
    for protagonist_action, adversary_action in zip(protagonist_actions, adversary_actions, strict=True):
        observation, reward, *_ = shared.step(protagonist_action, adversary_action)
        observations.append(observation)
        p_observation, p_reward, _, _, p_info = protagonist_view.step(protagonist_action)
        a_observation, a_reward, _, _, a_info = adversary_view.step(adversary_action)
        np.testing.assert_array_equal(p_observation, observation)
        np.testing.assert_array_equal(a_observation, observation)
        assert p_reward == reward == p_info["task_reward"] == a_info["task_reward"]
        assert a_reward == -reward
        assert p_info["adversary_action"] is adversary_action
        assert a_info["protagonist_action"] is protagonist_action
    # Called once per step, each time on the observation the learning side was just given.
    for recorded in (adversary_opponent.observations, protagonist_opponent.observations):
        assert len(recorded) == 20
        for seen, expected in zip(recorded, observations[:-1], strict=True):
            np.testing.assert_array_equal(seen, expected)


@pytest.mark.parametrize("deterministic", [True, False])
def test_an_sb3_model_opponent_is_asked_once_per_step(deterministic):
    adversary = SAC("MlpPolicy", AdversaryView("Pendulum"), seed=0)
    view = ProtagonistView("Pendulum")
    view.set_opponent(adversary, deterministic=deterministic)
    assert view.has_opponent and view.opponent is adversary
    observation, _ = view.reset(seed=0)
    with mock.patch.object(adversary, "predict", wraps=adversary.predict) as predict:
        for _ in range(5):
            next_observation, _, _, _, info = view.step(np.zeros(1, dtype=np.float32))
            assert predict.call_count == 1
            (seen,), kwargs = predict.call_args
            np.testing.assert_array_equal(seen, observation)
            assert kwargs == {"deterministic": deterministic}
            assert info["adversary_action"].shape == (1,)
            predict.reset_mock()
            observation = next_observation
    if deterministic:  # the action reported is the model's deterministic action on the last observation seen
        np.testing.assert_array_equal(
            info["adversary_action"], adversary.predict(seen, deterministic=True)[0]
        )


def test_without_an_opponent_the_protagonist_view_is_the_plain_task(random_actions):
    view, plain = ProtagonistView("Pendulum"), gym.make("Pendulum-v1")
    assert not view.has_opponent
    np.testing.assert_array_equal(view.reset(seed=2)[0], plain.reset(seed=2)[0])
    for action in random_actions(view.action_space, 10):
        observation, reward, _, _, info = view.step(action)
        plain_observation, plain_reward, *_ = plain.step(action)
        np.testing.assert_array_equal(observation, plain_observation)
        assert reward == plain_reward
        np.testing.assert_array_equal(info["adversary_action"], [0.0])


def test_without_an_opponent_the_protagonist_of_the_adversary_view_is_passive():
    view, shared = AdversaryView("InvertedPendulum"), make_shared_env("InvertedPendulum")
    view.reset(seed=0)
    shared.reset(seed=0)
    observation, reward, _, _, info = view.step(np.array([1.0, -1.0], dtype=np.float32))
    shared_observation, shared_reward, *_ = shared.step(np.zeros(1), np.array([1.0, -1.0]))
    np.testing.assert_array_equal(info["protagonist_action"], [0.0])
    np.testing.assert_array_equal(observation, shared_observation)
    assert reward == -shared_reward


def test_the_opponent_can_be_replaced_and_removed():
    view = ProtagonistView("Pendulum", max_force=1.0)
    view.reset(seed=0)
    assert view.step(np.zeros(1))[4]["adversary_action"] == 0.0
    view.set_opponent(lambda observation: np.array([0.5]))
    assert view.step(np.zeros(1))[4]["adversary_action"] == 0.5
    view.set_opponent(None)
    assert not view.has_opponent
    assert view.step(np.zeros(1))[4]["adversary_action"] == 0.0


def test_views_pass_overrides_and_accept_factories():
    view = AdversaryView("HopperHop", bodies=("foot",), max_force=2.0, horizon=7)
    assert (
        view.action_space.shape == (2,) and view.shared_env.max_force == 2.0 and view.shared_env.horizon == 7
    )
    view = ProtagonistView(lambda: AdversarialPendulumEnv(max_force=1.5))
    assert view.shared_env.max_force == 1.5
    with pytest.raises(TypeError, match=r"overrides \['max_force'\] need a task name"):
        ProtagonistView(lambda: AdversarialPendulumEnv(), max_force=1.5)
    with pytest.raises(TypeError, match=r"the task factory must return an AdversarialEnv, got PendulumEnv"):
        ProtagonistView(lambda: gym.make("Pendulum-v1").unwrapped)


def test_each_view_owns_its_shared_env():
    first, second = ProtagonistView("Pendulum"), ProtagonistView("Pendulum")
    assert first.shared_env is not second.shared_env


def test_bad_opponents_and_bad_opponent_actions_are_clear_errors():
    with pytest.raises(
        TypeError, match=r"opponent must be an SB3 model \(with predict\), a callable .* got int"
    ):
        ProtagonistView("Pendulum", opponent=3)
    view = ProtagonistView("CheetahRun", opponent=lambda observation: np.zeros(2))
    with pytest.raises(RuntimeError, match=r"CheetahRun: call reset\(\) before step\(\)"):
        view.step(np.zeros(6))
    view.reset(seed=0)
    with pytest.raises(
        ValueError, match=r"CheetahRun: the adversary action has shape \(2,\), expected \(6,\)"
    ):
        view.step(np.zeros(6))


def test_unknown_tasks_and_roles_name_what_exists():
    with pytest.raises(ValueError, match=r"Unknown task 'Cheetah'; the tasks are \[.*'CheetahRun'"):
        ProtagonistView("Cheetah")
    with pytest.raises(
        ValueError, match=r"Unknown view role 'Referee'; the roles are \['Protagonist', 'Adversary'\]"
    ):
        view_id("Pendulum", "Referee")


# Known, intended: dm_control observations are unbounded; Pendulum's and InvertedPendulum's protagonists keep
# their task's own action range.
@pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum) value is")
@pytest.mark.filterwarnings("ignore:.*symmetric and normalized")
@pytest.mark.parametrize("role", ["Protagonist", "Adversary"])
@pytest.mark.parametrize("name", list(TASKS))
def test_every_registered_view_passes_both_env_checkers(name, role):
    """Both checkers on the registered id (rendering is tested in test_envs_registration.py)."""
    env = gym.make(view_id(name, role))
    assert isinstance(env.unwrapped, ProtagonistView if role == "Protagonist" else AdversaryView)
    gymnasium_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped)


def test_the_trainer_wiring_on_two_sb3_models():
    """Both models on their own view, each wired in as the other's opponent (via the VecEnv, as SB3 holds it)."""
    protagonist = SAC("MlpPolicy", Monitor(ProtagonistView("Pendulum")), learning_starts=1000, seed=0)
    adversary = SAC("MlpPolicy", Monitor(AdversaryView("Pendulum")), learning_starts=1000, seed=1)
    protagonist.get_env().env_method("set_opponent", adversary, deterministic=False)
    adversary.get_env().env_method("set_opponent", protagonist, deterministic=True)
    assert protagonist.get_env().get_attr("has_opponent") == [True]
    with (
        mock.patch.object(adversary, "predict", wraps=adversary.predict) as adversary_predict,
        mock.patch.object(protagonist, "predict", wraps=protagonist.predict) as protagonist_predict,
    ):
        protagonist.learn(30)
        assert adversary_predict.call_count == 30 and protagonist_predict.call_count == 0
        adversary.learn(20)
        assert protagonist_predict.call_count == 20
    assert isinstance(protagonist.get_env(), DummyVecEnv)
    assert (
        protagonist.get_env().envs[0].unwrapped.shared_env
        is not adversary.get_env().envs[0].unwrapped.shared_env
    )


def test_a_view_of_something_that_is_not_a_task_names_it():
    with pytest.raises(
        TypeError, match=r"^task must be a task name or a factory of AdversarialEnvs .* got 5$"
    ):
        ProtagonistView(5)
    with pytest.raises(
        TypeError, match=r"^TemperatureEnv wraps an adversary-enabled env .* got \w*TimeLimit$"
    ):
        TemperatureEnv(gym.make("Pendulum-v1"))
