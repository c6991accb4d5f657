"""The evaluation as a plain SB3 user drives it: VecNormalize, reruns into one record, seeds, wrong envs."""

import random

import numpy as np
import pytest
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_uacer.envs import AdversaryView, ProtagonistView
from sb3_uacer.evaluation import (
    RobustnessEvalCallback,
    evaluate_against,
    evaluate_robustness,
    load_robustness_record,
    worst_case_evaluation,
)


def normalized_model(make_view) -> SAC:
    """A tiny SAC trained inside VecNormalize (statistics far from 0 / 1 after 40 Pendulum steps)."""
    env = VecNormalize(DummyVecEnv([make_view]), norm_reward=False)
    model = SAC("MlpPolicy", env, learning_starts=5, batch_size=8, policy_kwargs=dict(net_arch=[8]), seed=0)
    model.learn(40)
    return model


def hand_returns(model: SAC, env: ProtagonistView, grid, normalize) -> list[float]:
    """The sweep written out on ``grid``'s points (one episode each, seed 0 + point), acting on ``normalize(obs)``."""
    shared = env.shared_env
    returns = []
    for point, (row, column) in enumerate(
        (row, column) for row in grid.row_values for column in grid.column_values
    ):
        shared.physics_parameter("mass").set(row)
        shared.physics_parameter("length").set(column)
        torch.manual_seed(point)
        observation, _ = env.reset(seed=point)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(normalize(observation), deterministic=False)
            observation, reward, terminated, truncated, _ = env.step(action)
            total, done = total + reward, terminated or truncated
        returns.append(total)
    return returns


def test_a_model_trained_under_vec_normalize_is_swept_on_its_normalised_observations(
    pendulum_view, small_grid
) -> None:
    model = normalized_model(pendulum_view)
    vec_normalize = model.get_vec_normalize_env()
    mean, var = vec_normalize.obs_rms.mean.copy(), vec_normalize.obs_rms.var.copy()
    assert np.abs(mean).max() > 0.1  # the normalisation changes what the policy sees
    got = evaluate_robustness(model, pendulum_view(), small_grid).ravel()
    hand = hand_returns(model, pendulum_view(), small_grid, vec_normalize.normalize_obs)
    np.testing.assert_allclose(got, hand, rtol=1e-6)
    raw = hand_returns(model, pendulum_view(), small_grid, lambda observation: observation)
    assert not np.allclose(got, raw)  # on raw observations the policy acts otherwise
    np.testing.assert_array_equal(vec_normalize.obs_rms.mean, mean)  # read, not updated
    np.testing.assert_array_equal(vec_normalize.obs_rms.var, var)
    copies = [pendulum_view() for _ in range(2)]
    lockstep = evaluate_robustness(model, copies, small_grid, deterministic=True)
    one_env = evaluate_robustness(model, copies[0], small_grid, deterministic=True)
    np.testing.assert_allclose(lockstep, one_env, rtol=1e-5)


def test_a_vec_normalize_opponent_and_protagonist_act_on_normalised_observations(pendulum_view) -> None:
    protagonist = normalized_model(pendulum_view)
    horizon = pendulum_view().shared_env.horizon
    normalize = protagonist.get_vec_normalize_env().normalize_obs
    seen: list[np.ndarray] = []
    original = protagonist.predict

    def recording(observation, *args, **kwargs):
        seen.append(np.array(observation))
        return original(observation, *args, **kwargs)

    protagonist.predict = recording
    view = AdversaryView("Pendulum", opponent=protagonist, horizon=horizon)
    observation, _ = view.reset(seed=0)
    view.step(np.zeros(view.action_space.shape, dtype=np.float32))
    np.testing.assert_allclose(seen[0], normalize(observation), rtol=1e-6)
    seen.clear()
    evaluate_against(protagonist, "Pendulum", n_episodes=1, horizon=horizon)
    env = pendulum_view()
    env.reset(seed=0)
    first, _ = env.reset()  # evaluate_against seeds its env, then SB3's evaluate_policy resets it again
    np.testing.assert_allclose(seen[0].ravel(), normalize(first), rtol=1e-6)


def test_a_new_sb3_run_refuses_another_runs_record_and_a_resumed_one_drops_what_it_redoes(
    make_model, pendulum_view, small_grid, tmp_path
) -> None:
    path = tmp_path / "robustness.npz"
    model, _ = make_model()
    callback = RobustnessEvalCallback(pendulum_view(), small_grid, eval_freq=10, record_path=path)
    model.learn(30, callback=callback)
    np.testing.assert_array_equal(load_robustness_record(path).timesteps, [10, 20, 30])
    model.save(tmp_path / "at_30")
    model.learn(20, callback=callback, reset_num_timesteps=False)  # the same run goes on: 40, 50
    written = path.read_bytes()
    fresh, _ = make_model(seed=1)
    again = RobustnessEvalCallback(pendulum_view(), small_grid, eval_freq=10, record_path=path)
    with pytest.raises(FileExistsError, match=r"robustness.npz holds 5 evaluations of another run"):
        fresh.learn(20, callback=again)
    assert path.read_bytes() == written
    # a crash after 50 steps, resumed from the model saved at 30: 40 and 50 are redone, once each
    resumed = SAC.load(tmp_path / "at_30", env=pendulum_view())
    after_crash = RobustnessEvalCallback(pendulum_view(), small_grid, eval_freq=10, record_path=path)
    assert after_crash.best_mean_reward == load_robustness_record(path).robustness.max()
    with pytest.warns(UserWarning, match="2 evaluations after timestep 30, made before the model resumed"):
        resumed.learn(10, callback=after_crash, reset_num_timesteps=False)
    record = load_robustness_record(path)
    np.testing.assert_array_equal(record.timesteps, [10, 20, 30, 40])
    assert after_crash.best_mean_reward == record.robustness.max()
    assert after_crash.last_mean_reward == record.robustness[-1]


def test_the_worst_case_numbers_follow_the_seed_not_the_callers_rngs_which_they_leave_alone(
    pendulum_view,
) -> None:
    protagonist = SAC("MlpPolicy", pendulum_view(), policy_kwargs=dict(net_arch=[8]), seed=0)
    horizon = pendulum_view().shared_env.horizon

    def unseeded_attacker(env):
        return SAC("MlpPolicy", env, learning_starts=5, batch_size=8, policy_kwargs=dict(net_arch=[8]))

    results = []
    for caller_seed in (1, 2):
        torch.manual_seed(caller_seed)
        np.random.seed(caller_seed)
        random.seed(caller_seed)
        states = torch.get_rng_state(), np.random.get_state()[1].copy(), random.getstate()
        against = evaluate_against(
            protagonist, "Pendulum", n_episodes=2, deterministic=False, horizon=horizon
        )
        worst, _ = worst_case_evaluation(
            protagonist,
            "Pendulum",
            n_iterations=1,
            episodes_per_iteration=2,
            n_eval_episodes=2,
            make_adversary=unseeded_attacker,
            horizon=horizon,
        )
        assert torch.equal(torch.get_rng_state(), states[0])
        np.testing.assert_array_equal(np.random.get_state()[1], states[1])
        assert random.getstate() == states[2]
        results.append((against.mean_return, worst.mean_return))
    assert results[0] == results[1]


def test_the_training_env_cannot_be_the_eval_env(pendulum_view, small_grid) -> None:
    env = pendulum_view()
    model = SAC("MlpPolicy", env, learning_starts=5, batch_size=8, policy_kwargs=dict(net_arch=[8]))
    with pytest.raises(ValueError, match=r"^eval_env is the model's training env: the sweeps would reset"):
        model.learn(20, callback=RobustnessEvalCallback(env, small_grid, eval_freq=10))
    separate = RobustnessEvalCallback(pendulum_view(), small_grid, eval_freq=10)
    model.learn(20, callback=separate)
    assert len(separate.record) == 2


def test_evaluate_robustness_checks_its_arguments_as_the_callback(
    make_model, pendulum_view, small_grid
) -> None:
    model, _ = make_model()
    vec_env = make_vec_env(pendulum_view, n_envs=2)
    with pytest.raises(
        TypeError, match=r"^env must be a Gymnasium env .* got a DummyVecEnv: the sweep perturbs"
    ):
        evaluate_robustness(model, vec_env, small_grid)
    with pytest.raises(ValueError, match=r"^deterministic must be True or False, got 'no'$"):
        evaluate_robustness(model, pendulum_view(), small_grid, deterministic="no")
    with pytest.raises(ValueError, match=r"^seed must be an integer >= 0, got -1$"):
        evaluate_robustness(model, pendulum_view(), small_grid, seed=-1)
    by_name = evaluate_robustness(model, pendulum_view(), "Pendulum", deterministic=True)
    by_default = evaluate_robustness(model, pendulum_view(), deterministic=True)
    assert by_name.shape == by_default.shape == (11, 11, 1)
    np.testing.assert_array_equal(by_name, by_default)
    with pytest.raises(ValueError, match=r"^verbose must be an integer >= 0, got 'x'$"):
        RobustnessEvalCallback(pendulum_view(), small_grid, verbose="x")
    view_id = RobustnessEvalCallback("sb3_uacer/Pendulum-Protagonist-v0", small_grid)
    assert view_id.eval_env.shared_env.task_name == "Pendulum"
    stacked = RobustnessEvalCallback(pendulum_view(), small_grid)
    other, _ = make_model()
    other.observation_space = type(other.observation_space)(-1, 1, (4,), np.float32)
    with pytest.raises(ValueError, match=r"first the model's space, then the eval env's.*VecFrameStack"):
        stacked.init_callback(other)
