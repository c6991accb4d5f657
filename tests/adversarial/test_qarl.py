"""QARL through the trainer on the cheap task: shared temperatures, teacher records, resume."""

from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_uacer import UACERSAC, AdversarialTrainer
from sb3_uacer.adversarial import QARL, CheckpointEveryIterations, IterationCallback
from sb3_uacer.adversarial.methods import make_method
from sb3_uacer.envs import AdversaryView, ProtagonistView, make_shared_env
from sb3_uacer.envs.temperature import TemperatureEnv

HORIZON = 20
TINY = dict(learning_starts=20, batch_size=16, policy_kwargs=dict(net_arch=[8], n_critics=2))


def task() -> TemperatureEnv:
    return TemperatureEnv(make_shared_env("Pendulum", horizon=HORIZON))


def qarl_trainer(n_iterations: int = 3, seed: int = 0, **kwargs) -> AdversarialTrainer:
    protagonist = UACERSAC("MlpPolicy", ProtagonistView(task), seed=seed, **TINY)
    adversary = UACERSAC("MlpPolicy", AdversaryView(task), seed=seed + 1, ent_coef="observation", **TINY)
    method = QARL(performance_lower_bound=-1e9, teacher_kwargs=dict(update_every=4))
    return AdversarialTrainer(
        protagonist,
        adversary,
        method=method,
        n_iterations=n_iterations,
        episodes_per_agent=2,
        seed=seed,
        **kwargs,
    )


def test_both_phases_of_an_iteration_use_the_same_temperatures_and_the_teacher_learns() -> None:
    trainer = qarl_trainer(n_iterations=3)
    trainer.learn()
    steps = 3 * 2 * HORIZON
    pro = trainer.protagonist.replay_buffer.observations[:steps, 0, -1].reshape(3, 2, HORIZON)
    adv = trainer.adversary.replay_buffer.observations[:steps, 0, -1].reshape(3, 2, HORIZON)
    assert (pro == pro[..., :1]).all()  # one temperature per episode
    np.testing.assert_array_equal(pro[..., 0], adv[..., 0])  # the adversary's episodes used the same ones
    assert len(np.unique(pro[..., 0])) == 6 and (pro > 0).all()
    teacher = trainer.method.teacher
    assert teacher.num_records == 12 and teacher.num_update_attempts == 3 and teacher.num_pending == 0
    assert teacher.concentration < 50.0  # bound met (-1e9): the update moved k towards k* = 1


def test_qarl_resumes_exactly_with_its_teacher(tmp_path: Path) -> None:
    straight = qarl_trainer(n_iterations=4, seed=2)
    straight.learn()

    class StopAfterTwo(IterationCallback):
        def on_iteration_end(self, trainer, iteration):
            return iteration < 2

    first = qarl_trainer(
        n_iterations=4, seed=2, callbacks=[CheckpointEveryIterations(str(tmp_path)), StopAfterTwo()]
    )
    first.learn()
    resumed = AdversarialTrainer.load(tmp_path, env=task)
    assert isinstance(resumed.method, QARL) and resumed.method.teacher.num_records == 8
    resumed.learn()
    assert resumed.method.teacher.state_dict() == straight.method.teacher.state_dict()
    for a, b in zip(
        straight.protagonist.policy.parameters(), resumed.protagonist.policy.parameters(), strict=True
    ):
        assert th.equal(a, b)


def discounted(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """Per row (one episode), sum_t gamma^t r_t."""
    return (rewards * gamma ** np.arange(rewards.shape[-1])).sum(axis=-1)


def test_the_teacher_records_both_phases_and_updates_every_third_iteration_at_5_plus_5() -> None:
    """As the reference: 10 records per iteration, so 30 records (one update attempt) every 3 iterations."""
    horizon = 4

    def short_task() -> TemperatureEnv:
        return TemperatureEnv(make_shared_env("Pendulum", horizon=horizon))

    no_updates = dict(learning_starts=10**6, policy_kwargs=dict(net_arch=[4], n_critics=2))
    protagonist = UACERSAC("MlpPolicy", ProtagonistView(short_task), seed=0, **no_updates)
    adversary = UACERSAC("MlpPolicy", AdversaryView(short_task), seed=1, ent_coef="observation", **no_updates)
    attempts: list[int] = []

    class CountAttempts(IterationCallback):
        def on_iteration_end(self, trainer, iteration):
            attempts.append(trainer.method.teacher.num_update_attempts)

    method = QARL(performance_lower_bound=-1e9)
    trainer = AdversarialTrainer(
        protagonist,
        adversary,
        method=method,
        n_iterations=7,
        episodes_per_agent=5,
        seed=0,
        callbacks=[CountAttempts()],
    )
    trainer.learn()
    assert attempts == [0, 0, 1, 1, 1, 2, 2]

    # The pending records (iteration 7) against the buffers: the adversary's 5 episodes, then the protagonist's.
    teacher = method.teacher
    steps = 5 * horizon
    adv = trainer.adversary.replay_buffer
    pro = trainer.protagonist.replay_buffer
    adversary_rewards = adv.rewards[6 * steps : 7 * steps, 0].reshape(5, horizon)
    protagonist_rewards = pro.rewards[6 * steps : 7 * steps, 0].reshape(5, horizon)
    expected_returns = np.concatenate(
        [discounted(-adversary_rewards, 0.99), discounted(protagonist_rewards, 0.99)]
    )
    np.testing.assert_allclose(teacher.state_dict()["returns"], expected_returns, rtol=1e-5)
    temperatures = pro.observations[6 * steps : 7 * steps : horizon, 0, -1]
    np.testing.assert_array_equal(adv.observations[6 * steps : 7 * steps : horizon, 0, -1], temperatures)
    np.testing.assert_allclose(teacher.state_dict()["alphas"], np.tile(temperatures, 2), rtol=1e-6)


def test_qarl_needs_temperature_views_and_an_observation_temperature_adversary() -> None:
    protagonist = UACERSAC("MlpPolicy", ProtagonistView("Pendulum"), **TINY)
    adversary = UACERSAC("MlpPolicy", AdversaryView("Pendulum"), **TINY)
    with pytest.raises(ValueError, match="build the protagonist's view on TemperatureEnv"):
        AdversarialTrainer(protagonist, adversary, method="qarl", n_iterations=1).learn()
    protagonist = UACERSAC("MlpPolicy", ProtagonistView(task), **TINY)
    adversary = UACERSAC("MlpPolicy", AdversaryView(task), **TINY)
    with pytest.raises(
        ValueError, match=r"ent_coef='observation'\) or SB3's SAC\(ObservationTemperaturePolicy"
    ):
        AdversarialTrainer(protagonist, adversary, method="qarl", n_iterations=1).learn()
    adversary = UACERSAC("MlpPolicy", AdversaryView(task), ent_coef="observation", **TINY)
    with pytest.raises(ValueError, match="no paper performance lower bound for task 'Pendulum'"):
        AdversarialTrainer(protagonist, adversary, method="qarl", n_iterations=1).learn()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"performance_lower_bound": "x"},
            r"performance_lower_bound must be None \(the paper's value for the task\) or a finite number, "
            r"got 'x'",
        ),
        ({"performance_lower_bound": float("nan")}, r"performance_lower_bound must be None .*, got nan"),
        (
            {"teacher_kwargs": "x"},
            r"teacher_kwargs must be None or a mapping of QARLTemperatureTeacher arguments, got 'x'",
        ),
        (
            {"teacher_kwargs": {"bogus": 1}},
            r"teacher_kwargs: unknown key 'bogus'; allowed: initial_concentration, max_kl, rate, "
            r"target_concentration, update_every$",
        ),
        (
            {"teacher_kwargs": {"performance_lower_bound": 1.0}},
            r"teacher_kwargs: unknown key 'performance_lower",
        ),
        ({"teacher_kwargs": {"rate": -1}}, r"teacher_kwargs: rate=-1 must be a finite number > 0"),
        ({"teacher_kwargs": {"update_every": 0}}, r"teacher_kwargs: update_every=0 must be an integer >= 1"),
        ({"seed": "s"}, r"seed must be an integer >= 0, got 's'"),
        ({"seed": -1}, r"seed must be an integer >= 0, got -1"),
        ({"seed": 1.5}, r"seed must be an integer >= 0, got 1.5"),
    ],
)
def test_bad_arguments_are_refused_when_the_method_is_made(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        make_method("qarl", **kwargs)


def test_the_settings_check_asks_for_an_observation_temperature_adversary_and_a_bound() -> None:
    adversary = {"ent_coef": "observation"}
    QARL().check_settings("WalkerRun", {"protagonist": {}, "adversary": adversary})
    QARL(performance_lower_bound=-1e9).check_settings("Pendulum", {"protagonist": {}, "adversary": adversary})
    with pytest.raises(ValueError, match="no paper performance lower bound for task 'Pendulum'"):
        QARL().check_settings("Pendulum", {"protagonist": {}, "adversary": adversary})
    with pytest.raises(ValueError, match=r"adversary.ent_coef must be 'observation', got 'auto'$"):
        QARL().check_settings("WalkerRun", {"protagonist": {}, "adversary": {}})


def test_the_temperature_wrapper_keeps_the_tasks_render_rate() -> None:
    """Videos of QARL runs play at the task's control rate (CartpoleSwingupSparse: 0.01 s steps)."""
    wrapped = TemperatureEnv(make_shared_env("CartpoleSwingupSparse"))
    assert wrapped.metadata["render_fps"] == 100
    assert wrapped.metadata == wrapped.env.metadata


def test_the_teacher_updates_at_the_end_of_an_iteration_on_all_pending_records() -> None:
    """As the reference's buffer, read after each iteration: at 3 + 3 episodes and update_every=4 the
    first attempt takes iteration 1's 6 records (not 4 of them in the middle of the protagonist's phase)."""
    trainer = qarl_trainer(n_iterations=1)
    trainer.episodes_per_agent = 3
    trainer.learn()
    teacher = trainer.method.teacher
    assert (teacher.num_records, teacher.num_update_attempts, teacher.num_pending) == (6, 1, 0)


def test_numpy_settings_of_a_method_are_written_to_the_checkpoint(tmp_path: Path) -> None:
    protagonist = UACERSAC("MlpPolicy", ProtagonistView(task), seed=0, **TINY)
    adversary = UACERSAC("MlpPolicy", AdversaryView(task), seed=1, ent_coef="observation", **TINY)
    method = QARL(performance_lower_bound=np.float64(-1e9), teacher_kwargs=dict(update_every=np.int64(4)))
    trainer = AdversarialTrainer(protagonist, adversary, method=method, n_iterations=1, episodes_per_agent=2)
    trainer.learn()
    trainer.save(tmp_path)  # trainer.json: numpy scalars as the numbers they are
    resumed = AdversarialTrainer.load(tmp_path, env=task)
    assert resumed.method.teacher.update_every == 4
