"""Worst-case adversary evaluation: the protagonist stays frozen, the adversary trains M x E episodes."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_uacer.envs import ProtagonistView
from sb3_uacer.evaluation.worst_case import (
    evaluate_against,
    train_worst_case_adversary,
    worst_case_evaluation,
)

HORIZON = 30


def tiny_protagonist() -> SAC:
    return SAC(
        "MlpPolicy", ProtagonistView("Pendulum", horizon=HORIZON), policy_kwargs=dict(net_arch=[8]), seed=0
    )


def tiny_adversary(env) -> SAC:
    return SAC("MlpPolicy", env, policy_kwargs=dict(net_arch=[8]), learning_starts=20, batch_size=16, seed=1)


def snapshot(model) -> list[th.Tensor]:
    return [p.detach().clone() for p in model.policy.parameters()]


def test_worst_case_training_leaves_the_protagonist_unchanged() -> None:
    protagonist = tiny_protagonist()
    before, steps = snapshot(protagonist), protagonist.num_timesteps
    result, adversary = worst_case_evaluation(
        protagonist,
        "Pendulum",
        n_iterations=2,
        episodes_per_iteration=3,
        n_eval_episodes=4,
        make_adversary=tiny_adversary,
        horizon=HORIZON,
    )
    assert all(th.equal(a, b) for a, b in zip(before, snapshot(protagonist), strict=True))
    assert protagonist.num_timesteps == steps
    assert adversary.num_timesteps == 2 * 3 * HORIZON
    assert adversary.replay_buffer.size() == 2 * 3 * HORIZON
    assert result.n_episodes == 4 and np.isfinite(result.mean_return)


def test_evaluation_against_an_adversary_uses_its_forces() -> None:
    protagonist = tiny_protagonist()

    class FullForce:
        def predict(self, obs, state=None, episode_start=None, deterministic=False):
            return np.ones(1, dtype=np.float32), None  # views ask with one unbatched observation

    free = evaluate_against(protagonist, "Pendulum", None, n_episodes=3, horizon=HORIZON)
    again = evaluate_against(protagonist, "Pendulum", None, n_episodes=3, horizon=HORIZON)
    pushed = evaluate_against(protagonist, "Pendulum", FullForce(), n_episodes=3, horizon=HORIZON)
    assert free == again  # seeded: the same episodes
    assert pushed.mean_return != free.mean_return
    assert free.to_dict() == {"mean_return": free.mean_return, "std_return": free.std_return, "n_episodes": 3}


def test_no_adversary_is_sb3s_evaluate_policy_on_the_plain_task() -> None:
    protagonist = tiny_protagonist()
    protagonist.learn(300)  # a policy whose actions vary with the state
    result = evaluate_against(protagonist, "Pendulum", None, n_episodes=3, seed=4)
    env = Monitor(gym.make("Pendulum-v1"))
    env.reset(seed=4)
    mean, std = evaluate_policy(protagonist, env, n_eval_episodes=3, deterministic=True)
    assert (result.mean_return, result.std_return) == (mean, std)


def test_bad_input() -> None:
    protagonist = tiny_protagonist()
    with pytest.raises(ValueError, match=r"n_iterations \(M\) must be an integer >= 1, got 0"):
        train_worst_case_adversary(protagonist, "Pendulum", 0)
    with pytest.raises(ValueError, match="the protagonist observes"):
        evaluate_against(protagonist, "InvertedPendulum")
