"""Worst-case adversary evaluation: the protagonist stays frozen, the adversary trains M x E episodes."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_uacer import UACERSAC
from sb3_uacer.envs import ProtagonistView, make_shared_env
from sb3_uacer.envs.temperature import TemperatureEnv
from sb3_uacer.evaluation.worst_case import (
    PAPER_ADVERSARY,
    WorstCaseProtocol,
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
    with pytest.raises(ValueError, match=r"episodes_per_iteration must be an integer >= 1, got 2.5"):
        train_worst_case_adversary(protagonist, "Pendulum", 1, episodes_per_iteration=2.5)
    with pytest.raises(ValueError, match=r"n_eval_episodes must be an integer >= 1, got 0"):
        worst_case_evaluation(protagonist, "Pendulum", 1, n_eval_episodes=0)
    with pytest.raises(ValueError, match=r"n_episodes must be an integer >= 1, got True"):
        evaluate_against(protagonist, "Pendulum", n_episodes=True)
    with pytest.raises(ValueError, match="the protagonist observes"):
        evaluate_against(protagonist, "InvertedPendulum")


def test_the_default_attacker_is_one_plain_sac_with_the_papers_settings_and_the_protocol_is_recorded() -> (
    None
):
    protagonist = tiny_protagonist()
    result, adversary = worst_case_evaluation(
        protagonist,
        "Pendulum",
        n_iterations=1,
        episodes_per_iteration=1,
        n_eval_episodes=2,
        seed=3,
        horizon=HORIZON,
    )
    assert type(adversary) is UACERSAC and adversary.seed == 20_003
    assert (
        adversary.critic.n_critics == 2
        and not adversary.policy.diversity
        and adversary.policy.net_arch == [256] * 3
    )
    assert (adversary.batch_size, adversary.learning_starts, adversary.actor_learning_starts) == (
        256,
        3000,
        5000,
    )
    assert adversary.learning_rate == 1e-4 and adversary.qf_learning_rate == 3e-4
    assert adversary.ent_coef_learning_rate == 3e-4 and adversary.ent_coef == "auto_0.005"
    assert not adversary.uniform_warmup and adversary.train_freq.frequency == 3
    assert result.protocol == WorstCaseProtocol(
        "sb3_uacer.uacer_sac.uacer_sac:UACERSAC", PAPER_ADVERSARY, 1, 1, 2, deterministic=False, seed=3
    )
    assert result.to_dict()["protocol"]["deterministic"] is False
    mean, _ = worst_case_evaluation(
        protagonist, "Pendulum", 1, 1, 2, seed=3, deterministic=True, horizon=HORIZON
    )
    assert mean.protocol.deterministic and mean.mean_return != result.mean_return


def test_a_qarl_protagonist_faces_the_attacker_at_temperature_zero() -> None:
    def task() -> TemperatureEnv:
        return TemperatureEnv(make_shared_env("Pendulum", horizon=HORIZON))

    protagonist = SAC("MlpPolicy", ProtagonistView(task), policy_kwargs=dict(net_arch=[8]), seed=0)
    _, adversary = worst_case_evaluation(
        protagonist, task, n_iterations=1, episodes_per_iteration=2, n_eval_episodes=1
    )
    observations = adversary.replay_buffer.observations[: 2 * HORIZON, 0]
    assert observations.shape[1] == 4 and (observations[:, -1] == 0).all()
