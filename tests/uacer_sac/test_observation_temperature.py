"""QARL's adversary: the per-sample temperature read from the observation reaches both losses."""

import math
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.logger import configure
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.sac.policies import Actor

from sb3_uacer import UACERSAC
from sb3_uacer.common.observation_temperature import (
    ObservationTemperaturePolicy,
    uses_observation_temperature,
)
from sb3_uacer.envs import ProtagonistView, make_shared_env
from sb3_uacer.envs.temperature import TemperatureEnv

REWARD, LOG_PROB = 0.5, -1.3
ALPHAS = th.tensor([0.1, 0.2, 0.3, 0.4])
NEXT_ALPHAS = th.tensor([0.1, 0.2, 0.3, 0.5])  # a different next temperature shows which one the target uses


def view() -> ProtagonistView:
    return ProtagonistView(lambda: TemperatureEnv(make_shared_env("Pendulum", horizon=20)))


def feed_fixed_batch(model: SAC) -> None:
    """Make ``model.train`` see one fixed batch with temperatures ALPHAS / NEXT_ALPHAS and log pi = LOG_PROB."""
    model.set_logger(configure(None, []))
    model.critic_target.load_state_dict(model.critic.state_dict())
    batch = ReplayBufferSamples(
        observations=th.cat([th.zeros(4, 3), ALPHAS[:, None]], dim=1),
        actions=th.zeros(4, 1),
        next_observations=th.cat([th.ones(4, 3), NEXT_ALPHAS[:, None]], dim=1),
        dones=th.zeros(4, 1),
        rewards=th.full((4, 1), REWARD),
    )
    model.replay_buffer.sample = lambda batch_size, env=None: batch
    model.replay_buffer.size = lambda: 4
    action = th.zeros(4, 1, requires_grad=True)
    model.actor.action_dist.log_prob_from_params = lambda mean, log_std: (action, th.full((4,), LOG_PROB))


def test_per_sample_temperatures_reach_the_target_and_the_actor_loss() -> None:
    values, gamma, progress = [1.0, 2.0, 4.0], 0.9, 0.4
    model = UACERSAC(
        "MlpPolicy",
        view(),
        ent_coef="observation",
        gamma=gamma,
        learning_rate=0.0,
        qf_learning_rate=0.0,
        policy_kwargs=dict(net_arch=[8], n_critics=3),
    )
    assert model.ent_coef_optimizer is None and model.log_ent_coef is None
    with th.no_grad():
        for p in model.critic.parameters():
            p.zero_()
        model.critic.q_networks.out_bias.copy_(th.tensor(values).view(-1, 1))
    feed_fixed_batch(model)
    model.set_training_progress(progress)
    model.train(gradient_steps=1, batch_size=4)
    model._record_train_stats()

    q = np.array(values)
    aggregate = q.mean() + (0.85 * math.exp(-3 * progress) + 0.15) * q.std(ddof=1)
    target = REWARD + gamma * (aggregate - NEXT_ALPHAS.numpy() * LOG_PROB)
    critic_loss = 0.5 * sum(((c - target) ** 2).mean() for c in q)
    actor_loss = (ALPHAS.numpy() * LOG_PROB - aggregate).mean()
    logged = model.logger.name_to_value
    assert logged["train/critic_loss"] == pytest.approx(critic_loss, rel=1e-5)
    assert logged["train/actor_loss"] == pytest.approx(actor_loss, rel=1e-5)
    assert logged["train/ent_coef"] == pytest.approx(ALPHAS.mean().item())


def test_observation_temperature_trains_saves_and_loads(tmp_path: Path) -> None:
    env = view()
    env.shared_env.schedule([0.05, 0.01])
    model = UACERSAC(
        "MlpPolicy",
        env,
        ent_coef="observation",
        learning_starts=10,
        batch_size=8,
        policy_kwargs=dict(net_arch=[8]),
    )
    model.learn(40)
    model.save(tmp_path / "adversary")
    loaded = UACERSAC.load(tmp_path / "adversary", env=view())
    assert loaded.temperature_from_observation and loaded.ent_coef == "observation"
    loaded.learn(20, reset_num_timesteps=False)
    temperatures = model.replay_buffer.observations[:40, 0, -1]
    np.testing.assert_allclose(np.unique(temperatures), [0.01, 0.05], rtol=1e-6)


def test_observation_temperature_needs_a_nonnegative_last_component() -> None:
    match = r"a temperature read from the observation needs a 1-D Box observation whose last component"
    with pytest.raises(ValueError, match=match):
        UACERSAC("MlpPolicy", "Pendulum-v1", ent_coef="observation")
    with pytest.raises(ValueError, match=match):
        SAC(ObservationTemperaturePolicy, "Pendulum-v1", ent_coef=1.0)
    with pytest.raises(ValueError, match=r"ent_coef='observation' needs an ObservationTemperatureActor"):
        UACERSAC("MlpPolicy", view(), ent_coef="observation", policy_kwargs=dict(actor_class=Actor))


def test_sb3_sac_takes_the_per_sample_temperature_through_the_same_actor() -> None:
    values, gamma = [1.0, 2.0], 0.9
    model = SAC(
        ObservationTemperaturePolicy,
        view(),
        ent_coef=1.0,
        gamma=gamma,
        learning_rate=0.0,
        policy_kwargs=dict(net_arch=[8]),
    )
    assert uses_observation_temperature(model)
    with th.no_grad():
        for p in model.critic.parameters():
            p.zero_()
        for q_net, value in zip(model.critic.q_networks, values, strict=True):
            q_net[-1].bias.fill_(value)
    feed_fixed_batch(model)
    model.train(gradient_steps=1, batch_size=4)

    target = REWARD + gamma * (min(values) - NEXT_ALPHAS.numpy() * LOG_PROB)
    critic_loss = 0.5 * sum(((value - target) ** 2).mean() for value in values)
    actor_loss = (ALPHAS.numpy() * LOG_PROB - min(values)).mean()
    logged = model.logger.name_to_value
    assert logged["train/critic_loss"] == pytest.approx(critic_loss, rel=1e-5)
    assert logged["train/actor_loss"] == pytest.approx(actor_loss, rel=1e-5)
    assert not uses_observation_temperature(SAC(ObservationTemperaturePolicy, view(), ent_coef="auto"))
    assert not uses_observation_temperature(SAC("MlpPolicy", view(), ent_coef=1.0))


def test_temperature_env_schedules_one_temperature_per_episode() -> None:
    env = TemperatureEnv(make_shared_env("Pendulum", horizon=3), temperature=0.0)
    assert env.observation_space.shape == (4,) and env.observation_space.low[-1] == 0
    env.schedule([0.3, 0.7])
    seen = []
    for _ in range(3):
        observation, _ = env.reset(seed=0)
        seen.append(float(observation[-1]))
        for _ in range(3):
            observation, *_ = env.step(np.zeros(1, np.float32), np.zeros(1, np.float32))
            assert observation[-1] == pytest.approx(seen[-1])
    assert seen == pytest.approx([0.3, 0.7, 0.7])
    plain = make_shared_env("Pendulum", horizon=3)
    np.testing.assert_array_equal(plain.reset(seed=0)[0], env.reset(seed=0)[0][:3])
    with pytest.raises(ValueError, match=r"a temperature must be a finite number >= 0, got -0\.1"):
        env.schedule([0.2, -0.1])
