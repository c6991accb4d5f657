"""RobustnessEvalCallback and evaluate_robustness on Pendulum: schedule, logging, values, restore, record."""

import csv
import os

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback, StopTrainingOnRewardThreshold

from sb3_uacer.adversarial.trainer import AdversarialTrainer
from sb3_uacer.envs import ROBUSTNESS_GRIDS, AdversaryView, ProtagonistView, RobustnessGrid
from sb3_uacer.evaluation import (
    RobustnessEvalCallback,
    RobustnessRecord,
    evaluate_robustness,
    load_robustness_record,
    sweep_seed,
)
from sb3_uacer.evaluation import robustness as robustness_module


def hand_run(model, env, grid: RobustnessGrid, n_episodes: int, seed: int) -> np.ndarray:
    """The protocol written out: set each point's physics by hand, seed env and torch per episode, add up."""
    shared = env.unwrapped.shared_env
    row_parameter, column_parameter = (
        shared.physics_parameter(grid.rows),
        shared.physics_parameter(grid.columns),
    )
    nominal = row_parameter.get(), column_parameter.get()
    returns = np.empty((*grid.shape, n_episodes))
    for i, row_value in enumerate(grid.row_values):
        for j, column_value in enumerate(grid.column_values):
            row_parameter.set(row_value)
            column_parameter.set(column_value)
            for episode in range(n_episodes):
                episode_seed = seed + (i * grid.shape[1] + j) * n_episodes + episode
                torch.manual_seed(episode_seed)
                observation, _ = env.reset(seed=episode_seed)
                total, done = 0.0, False
                while not done:
                    action, _ = model.predict(observation, deterministic=False)
                    observation, reward, terminated, truncated, _ = env.step(action)
                    total += reward
                    done = terminated or truncated
                returns[i, j, episode] = total
    row_parameter.set(nominal[0])
    column_parameter.set(nominal[1])
    return returns


class FakeTrainer:
    """Just what the callback may use of the adversarial trainer."""

    def __init__(self, protagonist, n_iterations: int) -> None:
        self.protagonist = protagonist
        self.n_iterations = n_iterations
        self.iteration = 0


def _physics(env) -> tuple[float, float, float]:
    shared = env.unwrapped.shared_env
    return tuple(float(shared.physics_parameter(name).get()) for name in ("mass", "length", "gravity"))


def test_sb3_mode_evaluates_every_eval_freq_calls_logs_the_mean_and_matches_a_hand_run(
    make_model, pendulum_view, small_grid
):
    model, logs = make_model()
    hand_runs = []

    class HandRun(BaseCallback):
        def _on_step(self) -> bool:
            hand_runs.append(hand_run(self.model, pendulum_view(), small_grid, n_episodes=2, seed=3))
            return True

    callback = RobustnessEvalCallback(
        pendulum_view(), small_grid, n_eval_episodes=2, eval_freq=7, seed=3, callback_after_eval=HandRun()
    )
    model.learn(21, callback=callback)

    record = callback.record
    np.testing.assert_array_equal(record.timesteps, [7, 14, 21])
    np.testing.assert_array_equal(record.iterations, [-1, -1, -1])
    assert len(hand_runs) == 3
    np.testing.assert_array_equal(record.returns, np.stack(hand_runs))
    np.testing.assert_array_equal(record.robustness, [run.mean() for run in hand_runs])
    np.testing.assert_array_equal(callback.last_grid, hand_runs[-1].mean(axis=-1))
    assert not np.array_equal(hand_runs[0], hand_runs[-1])  # training moved the policy between evaluations
    assert logs.values("eval/robustness") == list(zip([7, 14, 21], record.robustness.tolist(), strict=True))
    assert callback.last_mean_reward == record.robustness[-1]
    assert callback.best_mean_reward == record.robustness.max()


def test_trainer_mode_evaluates_every_k_iterations_and_after_the_last(make_model, pendulum_view, small_grid):
    model, logs = make_model()
    trainer = FakeTrainer(model, n_iterations=7)
    callback = RobustnessEvalCallback(pendulum_view(), small_grid, every_iterations=3)
    callback.on_trainer_start(trainer)
    for iteration in range(1, 8):
        model.learn(5, reset_num_timesteps=False)
        assert callback.on_iteration_end(trainer, iteration) is True
    np.testing.assert_array_equal(callback.record.iterations, [3, 6, 7])  # the last iteration is evaluated
    callback.on_trainer_end(trainer)  # ... once

    np.testing.assert_array_equal(callback.record.iterations, [3, 6, 7])
    np.testing.assert_array_equal(callback.record.timesteps, [15, 30, 35])
    assert [step for step, _ in logs.values("eval/robustness")] == [15, 30, 35]
    np.testing.assert_array_equal(
        callback.record.returns[-1], hand_run(model, pendulum_view(), small_grid, 1, 0)
    )


def test_trainer_mode_without_start_hook_and_early_stops(make_model, pendulum_view, small_grid):
    model, _ = make_model()
    trainer = FakeTrainer(model, n_iterations=10)
    callback = RobustnessEvalCallback(pendulum_view(), small_grid, every_iterations=3)
    for iteration in range(1, 5):  # the trainer stops after iteration 4 for its own reasons
        callback.on_iteration_end(trainer, iteration)
    callback.on_trainer_end(trainer)
    np.testing.assert_array_equal(callback.record.iterations, [3, 4])  # the final protagonist is evaluated

    stopping = RobustnessEvalCallback(
        pendulum_view(),
        small_grid,
        every_iterations=2,
        callback_after_eval=StopTrainingOnRewardThreshold(reward_threshold=-np.inf),
    )
    assert stopping.on_iteration_end(trainer, 1) is True
    assert stopping.on_iteration_end(trainer, 2) is False  # SB3's stop callback ends training
    stopping.on_trainer_end(trainer)
    np.testing.assert_array_equal(stopping.record.iterations, [2])  # no second evaluation of iteration 2


def test_the_full_pendulum_grid_from_a_task_name_matches_a_hand_run(make_model, pendulum_view):
    model, _ = make_model()
    callback = RobustnessEvalCallback("Pendulum")
    assert isinstance(callback.eval_env, ProtagonistView)
    assert callback.grid == ROBUSTNESS_GRIDS["Pendulum"]
    env = pendulum_view()
    returns = evaluate_robustness(model, env, callback.grid, seed=11)
    assert returns.shape == (11, 11, 1)
    np.testing.assert_array_equal(returns, hand_run(model, pendulum_view(), callback.grid, 1, seed=11))
    assert _physics(env) == (1.0, 1.0, 10.0)


def test_sweeps_are_reproducible_and_leave_torch_rng_alone(make_model, pendulum_view, small_grid):
    model, _ = make_model()
    env = pendulum_view()
    torch.manual_seed(123)
    state = torch.get_rng_state()
    first = evaluate_robustness(model, env, small_grid, n_eval_episodes=2, seed=5)
    assert torch.equal(torch.get_rng_state(), state)
    torch.manual_seed(999)
    np.testing.assert_array_equal(
        evaluate_robustness(model, env, small_grid, n_eval_episodes=2, seed=5), first
    )
    assert not np.array_equal(evaluate_robustness(model, env, small_grid, n_eval_episodes=2, seed=6), first)
    deterministic = evaluate_robustness(model, env, small_grid, n_eval_episodes=2, seed=5, deterministic=True)
    assert not np.array_equal(deterministic, first)


def test_the_callback_does_not_change_training(make_model, pendulum_view, small_grid):
    plain, _ = make_model(seed=4)
    plain.learn(30)
    evaluated, _ = make_model(seed=4)
    evaluated.learn(30, callback=RobustnessEvalCallback(pendulum_view(), small_grid, eval_freq=10))
    for name, tensor in plain.policy.state_dict().items():
        torch.testing.assert_close(evaluated.policy.state_dict()[name], tensor, rtol=0, atol=0)


def test_nominal_physics_is_restored_after_a_sweep_and_when_the_policy_raises(
    make_model, pendulum_view, small_grid, monkeypatch
):
    model, _ = make_model()
    env = pendulum_view()
    evaluate_robustness(model, env, small_grid)
    assert _physics(env) == (1.0, 1.0, 10.0)

    calls = 0
    predict = model.predict

    def failing_predict(*args, **kwargs):
        nonlocal calls
        calls += 1
        if calls == 25:  # inside the third grid point
            raise RuntimeError("policy failed")
        return predict(*args, **kwargs)

    monkeypatch.setattr(model, "predict", failing_predict)
    with pytest.raises(RuntimeError, match="policy failed"):
        evaluate_robustness(model, env, small_grid)
    assert _physics(env) == (1.0, 1.0, 10.0)


def test_the_record_round_trips_and_a_resumed_run_appends(make_model, pendulum_view, small_grid, tmp_path):
    path = tmp_path / "run" / "robustness.npz"
    model, _ = make_model()
    trainer = FakeTrainer(model, n_iterations=4)
    first = RobustnessEvalCallback(pendulum_view(), small_grid, every_iterations=1, record_path=path, seed=2)
    for iteration in (1, 2):
        model.learn(5, reset_num_timesteps=False)
        first.on_iteration_end(trainer, iteration)
    saved = load_robustness_record(path)
    _assert_records_equal(saved, first.record)
    assert (
        saved.grid == small_grid
        and saved.n_eval_episodes == 1
        and saved.seed == 2
        and not saved.deterministic
    )

    resumed = RobustnessEvalCallback(
        pendulum_view(), small_grid, every_iterations=1, record_path=path, seed=2
    )
    _assert_records_equal(resumed.record, saved)
    assert resumed.best_mean_reward == saved.robustness.max()
    model.learn(5, reset_num_timesteps=False)
    resumed.on_iteration_end(trainer, 3)
    after = load_robustness_record(path)
    np.testing.assert_array_equal(after.iterations, [1, 2, 3])
    np.testing.assert_array_equal(after.timesteps, [5, 10, 15])
    np.testing.assert_array_equal(after.returns[:2], saved.returns)
    assert os.listdir(path.parent) == ["robustness.npz"]  # no temporary file left behind

    # A crash after iteration 3's evaluation, and a resume from the checkpoint of iteration 2: iteration 3 again.
    again = RobustnessEvalCallback(pendulum_view(), small_grid, every_iterations=1, record_path=path, seed=2)
    with pytest.warns(UserWarning, match="iteration 3 or later"):
        again.on_iteration_end(trainer, 3)
    replayed = load_robustness_record(path)
    np.testing.assert_array_equal(replayed.iterations, [1, 2, 3])
    np.testing.assert_array_equal(replayed.returns[:2], saved.returns)

    with pytest.raises(ValueError, match="another protocol"):
        RobustnessEvalCallback(pendulum_view(), small_grid, record_path=path, seed=3)


def test_a_new_run_refuses_the_record_of_another_run(make_model, pendulum_view, small_grid, tmp_path):
    path = tmp_path / "robustness.npz"
    model, _ = make_model()
    first = RobustnessEvalCallback(pendulum_view(), small_grid, every_iterations=1, record_path=path)
    first.on_trainer_start(FakeTrainer(model, 1))
    first.on_iteration_end(FakeTrainer(model, 1), 1)
    written = path.read_bytes()
    again = RobustnessEvalCallback(pendulum_view(), small_grid, every_iterations=1, record_path=path)
    with pytest.raises(FileExistsError, match=r"robustness.npz holds 1 evaluations of another run"):
        again.on_trainer_start(FakeTrainer(model, 1))  # a fresh trainer: iteration 0
    assert path.read_bytes() == written
    resumed = FakeTrainer(model, 2)
    resumed.iteration = 1  # a trainer loaded from its checkpoint continues the record
    again.on_trainer_start(resumed)
    again.on_iteration_end(resumed, 2)
    np.testing.assert_array_equal(load_robustness_record(path).iterations, [1, 2])


def test_a_failed_write_keeps_the_previous_record(
    make_model, pendulum_view, small_grid, tmp_path, monkeypatch
):
    path = tmp_path / "robustness.npz"
    model, _ = make_model()
    callback = RobustnessEvalCallback(pendulum_view(), small_grid, every_iterations=1, record_path=path)
    callback.on_iteration_end(FakeTrainer(model, 3), 1)
    before = path.read_bytes()

    def crash(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(robustness_module.np, "savez", crash)
    with pytest.raises(OSError, match="disk full"):
        callback.on_iteration_end(FakeTrainer(model, 3), 2)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["robustness.npz"]


def _assert_records_equal(actual: RobustnessRecord, expected: RobustnessRecord) -> None:
    assert actual.same_protocol(expected)
    for field in ("iterations", "timesteps", "robustness", "returns", "sweep_seconds"):
        np.testing.assert_array_equal(getattr(actual, field), getattr(expected, field))


def test_bad_settings_are_refused_early(make_model, pendulum_view, small_grid, tmp_path, monkeypatch):
    model, _ = make_model()
    with pytest.raises(
        ValueError, match=r"^a robustness grid varies two parameters, got 'mass' on both axes$"
    ):
        RobustnessGrid("mass", (1.0,), "mass", (2.0,))
    with pytest.raises(ValueError, match=r"^the robustness grid's 'mass' axis has no values$"):
        RobustnessGrid("mass", (), "length", (1.0,))
    monkeypatch.chdir(tmp_path)  # files of other kinds at record_path
    (tmp_path / "config.yml").write_text("a: 1")
    np.save(tmp_path / "array.npy", np.ones(3))
    np.savez(tmp_path / "other.npz", x=np.ones(3))
    for name in ("config.yml", "array.npy", "other.npz"):
        with pytest.raises(ValueError, match=rf"^{name} is not a robustness record \(the .npz file"):
            RobustnessEvalCallback(pendulum_view(), small_grid, record_path=name)
    with pytest.raises(ValueError, match=r"^deterministic must be True or False, got 'yes'$"):
        RobustnessEvalCallback(pendulum_view(), small_grid, deterministic="yes")
    with pytest.raises(ValueError, match=r"^n_eval_episodes must be an integer >= 1, got 0$"):
        evaluate_robustness(model, pendulum_view(), small_grid, n_eval_episodes=0)
    with pytest.raises(ValueError, match=r"^the robustness eval env must have no adversary"):
        evaluate_robustness(model, ProtagonistView("Pendulum", opponent=lambda obs: np.ones(1)), small_grid)
    with pytest.raises(ValueError, match=r"^the robustness eval env must have no adversary"):
        RobustnessEvalCallback(ProtagonistView("Pendulum", opponent=lambda obs: np.ones(1)), small_grid)
    with pytest.raises(TypeError, match="ProtagonistView"):
        RobustnessEvalCallback(AdversaryView("Pendulum"), small_grid)
    with pytest.raises(ValueError, match="'mass' must be > 0"):
        RobustnessEvalCallback(pendulum_view(), RobustnessGrid("mass", (1.0, -1.0), "length", (1.0,)))
    with pytest.raises(
        ValueError, match=r"the grid varies 'mass:pole', .* \(Pendulum: unknown physics parameter"
    ):
        RobustnessEvalCallback(pendulum_view(), RobustnessGrid("mass:pole", (1.0,), "length", (1.0,)))
    with pytest.raises(
        ValueError,
        match=r"the grid 'WalkerRun' varies 'mass:torso', which the eval env's task cannot .* grid=None",
    ):
        RobustnessEvalCallback(pendulum_view(), "WalkerRun")
    with pytest.raises(ValueError, match="No robustness grid"):
        RobustnessEvalCallback(pendulum_view(), "Acrobot")
    with pytest.raises(ValueError, match="n_eval_episodes"):
        RobustnessEvalCallback(pendulum_view(), small_grid, n_eval_episodes=0)
    wrapped = gym.wrappers.FrameStackObservation(pendulum_view(), 2)  # observations of shape (2, 3)
    callback = RobustnessEvalCallback(wrapped, small_grid)
    with pytest.raises(ValueError, match="Observation spaces do not match"):
        callback.on_trainer_start(FakeTrainer(model, 1))


def test_the_adversarial_trainer_drives_it(make_model, pendulum_view, small_grid, tmp_path):
    protagonist, _ = make_model()
    adversary = SAC(
        "MlpPolicy",
        AdversaryView("Pendulum", horizon=10),
        learning_starts=5,
        policy_kwargs=dict(net_arch=[8]),
    )
    callback = RobustnessEvalCallback(
        pendulum_view(), small_grid, every_iterations=3, record_path=tmp_path / "robustness.npz"
    )
    AdversarialTrainer(
        protagonist,
        adversary,
        method="rarl",
        n_iterations=4,
        episodes_per_agent=1,
        callbacks=[callback],
        log_folder=tmp_path / "logs",
        log_formats=("csv",),
    ).learn()
    record = load_robustness_record(tmp_path / "robustness.npz")
    np.testing.assert_array_equal(record.iterations, [3, 4])
    np.testing.assert_array_equal(record.timesteps, [30, 40])  # one 10-step protagonist episode per iteration
    np.testing.assert_array_equal(
        record.returns[-1], hand_run(protagonist, pendulum_view(), small_grid, 1, 0)
    )
    with open(tmp_path / "logs" / "protagonist" / "progress.csv") as file:
        logged = [float(row["eval/robustness"]) for row in csv.DictReader(file) if row["eval/robustness"]]
    assert logged == record.robustness.tolist()


def test_every_grid_point_is_visited_with_its_physics_inside_the_episode(pendulum_view):
    """A policy that reads the live physics at every step sees exactly the grid's values, in order."""
    env = pendulum_view()
    grid = RobustnessGrid("mass", (0.6, 1.4), "length", (0.7, 1.0, 1.3))
    seen: list[tuple[float, float]] = []

    class PhysicsProbe:
        observation_space = env.observation_space
        action_space = env.action_space
        device = torch.device("cpu")

        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            mass, length, _ = _physics(env)
            seen.append((mass, length))
            return np.zeros((len(observation), 1), dtype=np.float32), None  # a batch, as SB3's predict

    nominal = _physics(env)
    evaluate_robustness(PhysicsProbe(), env, grid, n_eval_episodes=1)
    steps = env.unwrapped.shared_env.horizon
    expected = [(m, length) for m in grid.row_values for length in grid.column_values for _ in range(steps)]
    np.testing.assert_allclose(seen, expected)
    assert _physics(env) == nominal


def _copies(make_env, n: int) -> list:
    return [make_env() for _ in range(n)]


def hand_lockstep(model, envs, grid: RobustnessGrid, n_episodes: int, seed: int) -> np.ndarray:
    """The batched protocol written out: episodes in row-major order, ``len(envs)`` at a time, each env set
    to its episode's point by hand, torch seeded with the batch's first episode seed, one stacked predict."""
    episodes = [
        (row_value, column_value, seed + (i * grid.shape[1] + j) * n_episodes + episode)
        for i, row_value in enumerate(grid.row_values)
        for j, column_value in enumerate(grid.column_values)
        for episode in range(n_episodes)
    ]
    returns = []
    for start in range(0, len(episodes), len(envs)):
        batch = episodes[start : start + len(envs)]
        torch.manual_seed(batch[0][2])
        observations = []
        for env, (row_value, column_value, episode_seed) in zip(envs, batch, strict=False):
            shared = env.unwrapped.shared_env
            shared.physics_parameter(grid.rows).set(row_value)
            shared.physics_parameter(grid.columns).set(column_value)
            observations.append(env.reset(seed=episode_seed)[0])
        totals = [0.0] * len(batch)
        for _ in range(envs[0].unwrapped.shared_env.horizon):  # Pendulum: no episode ends early
            actions, _ = model.predict(np.stack(observations), deterministic=False)
            for k, action in enumerate(actions):
                observations[k], reward, *_ = envs[k].step(action)
                totals[k] += float(reward)
        returns += totals
    for env in envs:
        shared = env.unwrapped.shared_env
        shared.physics_parameter(grid.rows).set(1.0)
        shared.physics_parameter(grid.columns).set(1.0)
    return np.array(returns).reshape(*grid.shape, n_episodes)


def test_a_lockstep_sweep_follows_the_batched_protocol(make_model, pendulum_view, small_grid):
    """3 envs, 4 points x 2 episodes: batches of 3, 3 and 2, each env at its own episode's point."""
    model, _ = make_model()
    model.learn(20)
    envs = _copies(pendulum_view, 3)
    returns = evaluate_robustness(model, envs, small_grid, n_eval_episodes=2, seed=4)
    np.testing.assert_array_equal(
        returns, hand_lockstep(model, _copies(pendulum_view, 3), small_grid, 2, seed=4)
    )
    assert all(_physics(env) == (1.0, 1.0, 10.0) for env in envs)
    np.testing.assert_array_equal(
        evaluate_robustness(model, envs, small_grid, n_eval_episodes=2, seed=4), returns
    )


def test_a_lockstep_sweep_of_a_deterministic_policy_matches_the_one_env_sweep(
    make_model, pendulum_view, small_grid
):
    """Same seeds, same physics per episode: only the batched matmuls' rounding differs."""
    model, _ = make_model()
    model.learn(20)
    one = evaluate_robustness(
        model, pendulum_view(), small_grid, n_eval_episodes=2, seed=1, deterministic=True
    )
    for n_envs in (2, 3, 8):
        lockstep = evaluate_robustness(
            model, _copies(pendulum_view, n_envs), small_grid, n_eval_episodes=2, seed=1, deterministic=True
        )
        np.testing.assert_allclose(lockstep, one, rtol=1e-5)
    assert len(np.unique(one)) == one.size  # every episode its own seed and point


class EndsEarly(gym.Wrapper):
    """Terminates after 2, 3, 4 or 5 steps, by the reset seed: episodes of one batch end at different steps."""

    def reset(self, *, seed=None, options=None):
        self.steps_left = 2 + seed % 4
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        self.steps_left -= 1
        return observation, reward, terminated or self.steps_left == 0, truncated, info


class DictObservation(gym.ObservationWrapper):
    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.observation_space = gym.spaces.Dict({"state": env.observation_space})

    def observation(self, observation):
        return {"state": observation}


@pytest.mark.parametrize("wrapper", [EndsEarly, DictObservation])
def test_lockstep_steps_each_episode_to_its_own_end_and_takes_dict_observations(
    wrapper, pendulum_view, small_grid
):
    model = SAC("MultiInputPolicy" if wrapper is DictObservation else "MlpPolicy", wrapper(pendulum_view()))
    model.policy.actor.mu.bias.data.fill_(0.5)  # a deterministic action that is not 0
    make_env = lambda: wrapper(pendulum_view())  # noqa: E731
    one = evaluate_robustness(model, make_env(), small_grid, n_eval_episodes=3, deterministic=True)
    lockstep = evaluate_robustness(
        model, _copies(make_env, 5), small_grid, n_eval_episodes=3, deterministic=True
    )
    np.testing.assert_allclose(lockstep, one, rtol=1e-5)


def test_the_callback_runs_n_envs_copies_and_keeps_n_envs_in_its_record(
    make_model, pendulum_view, small_grid, tmp_path
):
    path = tmp_path / "robustness.npz"
    model, _ = make_model()
    trainer = FakeTrainer(model, n_iterations=2)
    callback = RobustnessEvalCallback(
        pendulum_view(), small_grid, every_iterations=1, n_envs=3, record_path=path
    )
    assert len(callback.eval_envs) == 3 and callback.eval_envs[0] is callback.eval_env
    assert len({id(env.unwrapped.shared_env) for env in callback.eval_envs}) == 3
    callback.on_iteration_end(trainer, 1)
    np.testing.assert_array_equal(
        callback.record.returns[0], hand_lockstep(model, _copies(pendulum_view, 3), small_grid, 1, seed=0)
    )
    assert load_robustness_record(path).n_envs == 3
    RobustnessEvalCallback(pendulum_view(), small_grid, n_envs=3, record_path=path)  # continues
    with pytest.raises(ValueError, match=r"another protocol .* n_envs 3"):
        RobustnessEvalCallback(pendulum_view(), small_grid, record_path=path)
    with pytest.raises(ValueError, match="n_envs must be an integer >= 1, got 0"):
        RobustnessEvalCallback(pendulum_view(), small_grid, n_envs=0)
    with pytest.raises(ValueError, match="at least one env, got an empty sequence"):
        evaluate_robustness(model, [], small_grid)


def test_a_record_written_before_n_envs_existed_ran_one_env(pendulum_view, small_grid, tmp_path):
    record = RobustnessRecord.empty(small_grid, 1, False, 0, n_envs=4).append(2, 20, np.ones((2, 2, 1)), 0.1)
    record.save(tmp_path / "new.npz")
    with np.load(tmp_path / "new.npz") as data:
        older = {key: data[key] for key in data.files if key not in ("n_envs", "protocol", "episode_seeds")}
    np.savez(tmp_path / "old.npz", **older)
    old = load_robustness_record(tmp_path / "old.npz")
    assert (old.n_envs, old.protocol, old.episode_seeds) == (1, "physical", "fixed")
    assert old.same_protocol(RobustnessRecord.empty(small_grid, 1, False, 0))
    assert load_robustness_record(tmp_path / "new.npz").n_envs == 4


def test_sweep_seeds_are_fixed_or_drawn_per_sweep_from_the_seed_and_the_iteration() -> None:
    assert sweep_seed(7, "fixed", 5) == sweep_seed(7, "fixed", 10) == 7
    drawn = {sweep_seed(seed, "per_sweep", when) for seed in (0, 1) for when in (5, 10)}
    assert len(drawn) == 4  # independent across sweeps and across runs
    for seed, iteration in ((0, 5), (3, 10), (7, 200)):
        drawn = sweep_seed(seed, "per_sweep", iteration)
        training = {
            int(np.random.SeedSequence([seed, iteration, agent]).generate_state(1)[0]) for agent in (0, 1)
        }
        # AdversarialTrainer._phase_seed: the phases' resets of that iteration (31 bits of them too)
        assert drawn not in training | {value >> 1 for value in training}
        assert 0 <= drawn < 2**31  # the episodes' offsets keep every reset seed below 2**32
    with pytest.raises(ValueError, match=r"episode_seeds must be one of 'fixed', 'per_sweep', got 'fresh'"):
        sweep_seed(0, "fresh", 5)


def test_per_sweep_seeds_give_each_sweep_its_own_episodes(make_model, pendulum_view, small_grid, tmp_path):
    model, _ = make_model()
    trainer = FakeTrainer(model, n_iterations=2)
    path = tmp_path / "robustness.npz"
    callback = RobustnessEvalCallback(
        pendulum_view(), small_grid, every_iterations=1, seed=3, episode_seeds="per_sweep", record_path=path
    )
    callback.on_trainer_start(trainer)
    for iteration in (1, 2):
        callback.on_iteration_end(trainer, iteration)  # the same policy twice: only the seeds differ
        np.testing.assert_array_equal(
            callback.record.returns[-1],
            hand_run(model, pendulum_view(), small_grid, 1, sweep_seed(3, "per_sweep", iteration)),
        )
    assert not np.array_equal(callback.record.returns[0], callback.record.returns[1])
    assert load_robustness_record(path).episode_seeds == "per_sweep"
    with pytest.raises(ValueError, match=r"another protocol .* episode_seeds 'per_sweep'"):
        RobustnessEvalCallback(pendulum_view(), small_grid, seed=3, record_path=path)
    with pytest.raises(ValueError, match=r"episode_seeds must be one of 'fixed', 'per_sweep', got 'x'"):
        RobustnessEvalCallback(pendulum_view(), small_grid, episode_seeds="x")
    with pytest.raises(ValueError, match=r"seed must be an integer >= 0, got -1"):
        RobustnessEvalCallback(pendulum_view(), small_grid, seed=-1)
    assert type(RobustnessEvalCallback(pendulum_view(), small_grid, seed=np.int64(2)).seed) is int
