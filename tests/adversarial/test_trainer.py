"""The adversarial trainer on the cheap Pendulum task with tiny networks."""

import json
import math
import os
import stat
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CheckpointCallback,
    EvalCallback,
    StopTrainingOnMaxEpisodes,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecNormalize

from sb3_uacer import UACERSAC, AdversarialTrainer
from sb3_uacer.adversarial import AdversarialMethod, CheckpointEveryIterations, IterationCallback, Phase
from sb3_uacer.adversarial.methods import RARL
from sb3_uacer.envs import AdversaryView, ProtagonistView
from sb3_uacer.envs.registration import make_shared_env
from sb3_uacer.envs.temperature import TemperatureEnv

HORIZON = 40
TINY = dict(learning_starts=30, batch_size=16, policy_kwargs=dict(net_arch=[16], n_critics=2))


def models(algo: type = UACERSAC, seed: int = 0, **kwargs) -> tuple:
    settings = {**TINY, **kwargs}
    if algo is SAC:
        settings["policy_kwargs"] = dict(net_arch=[16])
    protagonist = algo("MlpPolicy", ProtagonistView("Pendulum", horizon=HORIZON), seed=seed, **settings)
    adversary = algo("MlpPolicy", AdversaryView("Pendulum", horizon=HORIZON), seed=seed + 1, **settings)
    return protagonist, adversary


def trainer(n_iterations: int = 3, seed: int = 0, **kwargs) -> AdversarialTrainer:
    protagonist, adversary = models(seed=seed)
    return AdversarialTrainer(
        protagonist, adversary, n_iterations=n_iterations, episodes_per_agent=1, seed=seed, **kwargs
    )


def parameters(model) -> list[th.Tensor]:
    return [p.detach().clone() for p in model.policy.parameters()]


class FrozenCheck(BaseCallback):
    """Snapshots the other model at the start of each learn() of this one, compares at its end."""

    def __init__(self, other) -> None:
        super().__init__()
        self.other = other
        self.checked = 0

    def _on_training_start(self) -> None:
        self.before = parameters(self.other)
        self.buffer_pos = (self.other.replay_buffer.pos, self.other.replay_buffer.full)
        self.other_steps = self.other.num_timesteps

    def _on_training_end(self) -> None:
        after = parameters(self.other)
        assert all(th.equal(a, b) for a, b in zip(self.before, after, strict=True))
        assert (self.other.replay_buffer.pos, self.other.replay_buffer.full) == self.buffer_pos
        assert self.other.num_timesteps == self.other_steps
        self.checked += 1

    def _on_step(self) -> bool:
        return True


def test_the_frozen_side_is_frozen() -> None:
    protagonist, adversary = models()
    adversary_check, protagonist_check = FrozenCheck(protagonist), FrozenCheck(adversary)
    AdversarialTrainer(
        protagonist,
        adversary,
        n_iterations=2,
        episodes_per_agent=1,
        adversary_callback=adversary_check,
        protagonist_callback=protagonist_check,
    ).learn()
    assert adversary_check.checked == protagonist_check.checked == 2


class RecordRewards(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.rewards: list[float] = []
        self.task_rewards: list[float] = []

    def _on_step(self) -> bool:
        self.rewards.append(float(self.locals["rewards"][0]))
        self.task_rewards.append(float(self.locals["infos"][0]["task_reward"]))
        return True


def test_each_buffer_holds_exactly_its_own_phases_with_the_right_sign() -> None:
    protagonist, adversary = models()
    pro_record, adv_record = RecordRewards(), RecordRewards()
    AdversarialTrainer(
        protagonist,
        adversary,
        n_iterations=3,
        episodes_per_agent=2,
        protagonist_callback=pro_record,
        adversary_callback=adv_record,
    ).learn()
    steps = 3 * 2 * HORIZON
    assert protagonist.num_timesteps == adversary.num_timesteps == steps
    assert protagonist.replay_buffer.size() == adversary.replay_buffer.size() == steps
    pro_rewards = protagonist.replay_buffer.rewards[:steps, 0]
    adv_rewards = adversary.replay_buffer.rewards[:steps, 0]
    np.testing.assert_allclose(pro_rewards, pro_record.rewards, rtol=1e-6)
    np.testing.assert_allclose(adv_rewards, adv_record.rewards, rtol=1e-6)
    np.testing.assert_allclose(pro_rewards, pro_record.task_rewards, rtol=1e-6)
    np.testing.assert_allclose(adv_rewards, -np.array(adv_record.task_rewards), rtol=1e-6)
    assert (pro_rewards <= 0).all() and (adv_rewards >= 0).all()  # Pendulum's reward is a negative cost
    buffer = protagonist.replay_buffer
    assert buffer.dones[:steps, 0].sum() == buffer.timeouts[:steps, 0].sum() == 3 * 2
    assert (buffer.dones[:steps, 0] * (1 - buffer.timeouts[:steps, 0])).sum() == 0  # truncations: bootstrap


class Recorder(IterationCallback):
    def __init__(self) -> None:
        self.seen: list[tuple] = []

    def on_iteration_end(self, trainer: AdversarialTrainer, iteration: int) -> bool:
        self.seen.append(
            (
                iteration,
                trainer.protagonist.beta,
                trainer.adversary.beta,
                trainer.protagonist.actor.optimizer.param_groups[0]["lr"],
                trainer.adversary.actor.optimizer.param_groups[0]["lr"],
            )
        )
        return True


def test_both_models_follow_the_global_schedule() -> None:
    protagonist, adversary = models(learning_rate=LinearSchedule(1e-3, 1e-4, 1.0))
    recorder = Recorder()
    n = 4
    AdversarialTrainer(
        protagonist, adversary, n_iterations=n, episodes_per_agent=1, callbacks=[recorder]
    ).learn()
    assert [row[0] for row in recorder.seen] == [1, 2, 3, 4]
    for iteration, pro_beta, adv_beta, pro_lr, adv_lr in recorder.seen:
        expected_beta = 0.85 * math.exp(-3 * iteration / n) + 0.15
        assert pro_beta == pytest.approx(expected_beta) and adv_beta == pytest.approx(expected_beta)
        expected_lr = 1e-3 + (1e-4 - 1e-3) * iteration / n
        assert pro_lr == pytest.approx(expected_lr) and adv_lr == pytest.approx(expected_lr)
    assert recorder.seen[-1][1] == pytest.approx(0.1923, abs=1e-4)


def test_sb3_models_follow_the_global_schedule_too() -> None:
    protagonist, adversary = models(algo=SAC, learning_rate=LinearSchedule(1e-3, 1e-4, 1.0))
    lrs = []

    class LearningRates(IterationCallback):
        def on_iteration_end(self, trainer, iteration):
            lrs.append(trainer.protagonist.actor.optimizer.param_groups[0]["lr"])
            return True

    AdversarialTrainer(
        protagonist, adversary, n_iterations=2, episodes_per_agent=1, callbacks=[LearningRates()]
    ).learn()
    assert lrs == pytest.approx([1e-3 + (1e-4 - 1e-3) * n / 2 for n in (1, 2)])


def test_sb3_callbacks_keep_counting_across_iterations(tmp_path: Path) -> None:
    protagonist, adversary = models()
    evaluation = EvalCallback(
        ProtagonistView("Pendulum", horizon=HORIZON),
        eval_freq=HORIZON,
        n_eval_episodes=1,
        log_path=str(tmp_path / "eval"),
        warn=False,
    )
    checkpoints = CheckpointCallback(save_freq=2 * HORIZON, save_path=str(tmp_path / "ckpt"))
    AdversarialTrainer(
        protagonist,
        adversary,
        n_iterations=4,
        episodes_per_agent=1,
        protagonist_callback=[evaluation, checkpoints],
    ).learn()
    assert evaluation.n_calls == 4 * HORIZON
    assert np.load(tmp_path / "eval" / "evaluations.npz")["timesteps"].tolist() == [40, 80, 120, 160]
    assert sorted(p.name for p in (tmp_path / "ckpt").iterdir()) == [
        "rl_model_160_steps.zip",
        "rl_model_80_steps.zip",
    ]


def test_one_logger_per_model_for_the_whole_run_and_one_progress_bar(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    trainer(n_iterations=3, log_folder=tmp_path, progress_bar=True).learn()
    assert "3/3" in capsys.readouterr().err.rsplit("\r", 1)[-1]  # the bar over the iterations, at its end
    for agent in ("protagonist", "adversary"):
        lines = (tmp_path / agent / "progress.csv").read_text().splitlines()
        header = lines[0].split(",")
        rows = [dict(zip(header, line.split(","), strict=True)) for line in lines[1:]]
        assert [row["iteration/n"] for row in rows] == ["1", "2", "3"]
        assert all(row["iteration/beta"] and row["iteration/phase_return"] for row in rows)
        assert list((tmp_path / agent).glob("events.out.tfevents.*"))


def test_close_closes_the_log_files_and_leaves_the_models_usable(tmp_path: Path) -> None:
    with trainer(n_iterations=1, log_folder=tmp_path / "logs", log_formats=["csv"]) as run:
        run.learn()
        files = [output.file for model in run.models.values() for output in model.logger.output_formats]
        assert files and not any(handle.closed for handle in files)
    assert all(handle.closed for handle in files)
    run.close()  # twice: nothing happens
    with pytest.raises(RuntimeError, match="this trainer is closed"):
        run.learn()
    run.protagonist.tensorboard_log = str(tmp_path / "alone")
    run.protagonist.learn(20, tb_log_name="alone", reset_num_timesteps=False)  # SB3 makes a logger
    assert list((tmp_path / "alone").glob("alone_*/events.out.tfevents.*"))


def test_resume_continues_exactly(tmp_path: Path) -> None:
    straight = trainer(n_iterations=4, seed=3)
    straight.learn()

    class StopAfterTwo(IterationCallback):  # as a run killed after its second checkpoint
        def on_iteration_end(self, trainer, iteration):
            return iteration < 2

    first = trainer(
        n_iterations=4, seed=3, callbacks=[CheckpointEveryIterations(str(tmp_path / "run")), StopAfterTwo()]
    )
    first.learn()
    assert first.iteration == 2
    with pytest.warns(UserWarning, match="the run's callbacks StopAfterTwo cannot be rebuilt"):
        resumed = AdversarialTrainer.load(tmp_path / "run", env=_pendulum)
    assert resumed.iteration == 2 and resumed.n_iterations == 4
    resumed.learn()

    assert resumed.iteration == 4
    assert resumed.protagonist.num_timesteps == straight.protagonist.num_timesteps
    assert resumed.protagonist.beta == pytest.approx(straight.protagonist.beta)
    for a, b in zip(parameters(straight.protagonist), parameters(resumed.protagonist), strict=True):
        assert th.equal(a, b)
    for a, b in zip(parameters(straight.adversary), parameters(resumed.adversary), strict=True):
        assert th.equal(a, b)
    assert [h["protagonist_return"] for h in resumed.history] == [
        h["protagonist_return"] for h in straight.history
    ]


def test_a_new_run_refuses_the_checkpoint_folder_of_another_run(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    trainer(n_iterations=1, callbacks=[CheckpointEveryIterations(folder)]).learn()
    published = sorted(path.name for path in folder.iterdir())
    mask = os.umask(0o022)
    os.umask(mask)
    checkpoint = folder / (folder / "LATEST").read_text()
    assert stat.S_IMODE(checkpoint.stat().st_mode) == 0o777 & ~mask  # not tempfile's 0700: others may read
    fresh = trainer(n_iterations=1, callbacks=[CheckpointEveryIterations(folder)])
    message = r"run holds the checkpoint checkpoint-000001-\w+ of another run, which saving would replace"
    with pytest.raises(FileExistsError, match=message):
        fresh.learn()
    assert fresh.iteration == 0 and fresh.protagonist.num_timesteps == 0  # refused before training
    with pytest.raises(FileExistsError, match=message):
        fresh.save(folder)
    assert sorted(path.name for path in folder.iterdir()) == published
    resumed = AdversarialTrainer.load(folder, env=_pendulum)
    resumed.n_iterations = 2
    resumed.learn()  # the run's own folder
    assert (folder / "LATEST").read_text().startswith("checkpoint-000002-")


def test_checkpoint_settings_are_checked_when_made() -> None:
    with pytest.raises(ValueError, match=r"every must be an integer >= 1, got 1.5"):
        CheckpointEveryIterations("run", every=1.5)
    with pytest.raises(TypeError, match=r"path must be a folder's path \(str or os.PathLike\), got None"):
        CheckpointEveryIterations(None)
    with pytest.raises(ValueError, match=r"save_replay_buffers must be True or False, got 'no'"):
        CheckpointEveryIterations("run", save_replay_buffers="no")


def _pendulum():
    from sb3_uacer.envs import make_shared_env

    return make_shared_env("Pendulum", horizon=HORIZON)


def test_checkpoints_are_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    run = trainer(n_iterations=2)
    run.learn()
    first = run.save(tmp_path)

    write = run._replay_checkpointer.write

    def crash(name, *args, **kwargs):
        if name == "adversary":  # after the protagonist's segments
            raise KeyboardInterrupt("killed while writing")
        return write(name, *args, **kwargs)

    monkeypatch.setattr(run._replay_checkpointer, "write", crash)
    run.iteration = 3
    with pytest.raises(KeyboardInterrupt):
        run.save(tmp_path)
    assert (tmp_path / "LATEST").read_text() == first.name
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["LATEST", first.name, "replay"])
    loaded = AdversarialTrainer.load(tmp_path, env=_pendulum)
    assert loaded.iteration == 2
    state = json.loads((first / "trainer.json").read_text())
    assert state["models"] == {
        "protagonist": "sb3_uacer.uacer_sac.uacer_sac:UACERSAC",
        "adversary": "sb3_uacer.uacer_sac.uacer_sac:UACERSAC",
    }


class AdversaryOnly(AdversarialMethod):
    name = "adversary-only"

    def phases(self, trainer, iteration):
        return [Phase("adversary", 1)]


def test_methods_plug_in_without_touching_the_loop() -> None:
    protagonist, adversary = models()
    AdversarialTrainer(protagonist, adversary, method=AdversaryOnly(), n_iterations=2).learn()
    assert protagonist.num_timesteps == 0 and adversary.num_timesteps == 2 * HORIZON


def test_sac_runs_as_many_protagonist_steps_on_the_zero_force_view() -> None:
    rarl = trainer(n_iterations=2)
    rarl.learn()
    protagonist, _ = models()
    sac = AdversarialTrainer(protagonist, None, method="sac", n_iterations=2, episodes_per_agent=1)
    sac.learn()
    assert protagonist.num_timesteps == rarl.protagonist.num_timesteps == 2 * HORIZON
    assert not sac.protagonist_view.has_opponent


def test_an_sb3_callback_can_stop_training() -> None:
    class StopAfter(BaseCallback):
        def _on_step(self) -> bool:
            return self.n_calls < 10

    run = trainer(n_iterations=3, protagonist_callback=StopAfter())
    with pytest.warns(UserWarning, match=r"the protagonist stopped training in iteration 1, before its end: "
                      r"the trainer's iteration stays 0"):  # fmt: skip
        run.learn()
    assert run.iteration == 0 and run.protagonist.num_timesteps == 10


@pytest.mark.parametrize("agent", ["protagonist", "adversary"])
def test_a_stop_on_a_phases_last_step_is_not_lost(agent: str, recwarn: pytest.WarningsRecorder) -> None:
    stop = StopTrainingOnMaxEpisodes(2)  # asks to stop on the step that ends the agent's 2nd phase
    run = trainer(n_iterations=5, **{f"{agent}_callback": stop})
    run.learn()
    if agent == "protagonist":  # the iteration's last phase: iteration 2 is complete, then it stops
        assert run.iteration == 2 and not recwarn.list
    else:
        assert run.iteration == 1 and "stopped training in iteration 2" in str(
            recwarn.pop(UserWarning).message
        )
    assert (
        run.adversary.num_timesteps == 2 * HORIZON
        and run.protagonist.num_timesteps == run.iteration * HORIZON
    )


def test_learn_after_the_last_iteration_says_so() -> None:
    run = trainer(n_iterations=1)
    run.learn()
    with pytest.warns(UserWarning, match=r"all 1 iterations are done, so learn\(\) trains nothing: raise "
                      r"trainer.n_iterations"):  # fmt: skip
        run.learn()
    run.n_iterations = 2
    run.learn()
    assert run.iteration == 2


def test_a_seeded_trainer_with_unseeded_models_is_warned_about() -> None:
    protagonist = UACERSAC("MlpPolicy", ProtagonistView("Pendulum", horizon=HORIZON), **TINY)
    _, adversary = models()
    with pytest.warns(UserWarning, match=r"^the protagonist was built without seed=, so the trainer's seed "
                      r"alone does not make the run reproducible"):  # fmt: skip
        AdversarialTrainer(protagonist, adversary, seed=0)


def test_bad_input_is_reported_before_training() -> None:
    protagonist, adversary = models()
    with pytest.raises(ValueError, match="n_iterations must be an integer >= 1, got 0"):
        AdversarialTrainer(protagonist, adversary, n_iterations=0)
    with pytest.raises(ValueError, match=r"episodes_per_agent must be an integer >= 1, got 2\.5"):
        AdversarialTrainer(protagonist, adversary, episodes_per_agent=2.5)
    with pytest.raises(ValueError, match="unknown method 'qarl2'; allowed: cat, mixedne-ld, qarl, rarl, sac"):
        AdversarialTrainer(protagonist, adversary, method="qarl2")
    with pytest.raises(ValueError, match="method 'rarl' trains an adversary: pass adversary="):
        AdversarialTrainer(protagonist, None)
    with pytest.raises(ValueError, match="method 'sac' trains no adversary: pass adversary=None"):
        AdversarialTrainer(protagonist, adversary, method="sac")
    with pytest.raises(TypeError, match=r"must be an SB3 off-policy model .* got PPO"):
        AdversarialTrainer(PPO("MlpPolicy", ProtagonistView("Pendulum"), n_steps=64), adversary)
    plain = UACERSAC("MlpPolicy", "Pendulum-v1", **TINY)
    with pytest.raises(
        ValueError, match=r"the protagonist's env must be a ProtagonistView .* got PendulumEnv"
    ):
        AdversarialTrainer(plain, adversary)
    with pytest.raises(
        ValueError, match=r"the adversary's env must be an AdversaryView .* got ProtagonistView"
    ):
        AdversarialTrainer(protagonist, protagonist)
    other_task = UACERSAC("MlpPolicy", AdversaryView("InvertedPendulum"), **TINY)
    with pytest.raises(ValueError, match="different tasks: 'Pendulum' vs 'InvertedPendulum'"):
        AdversarialTrainer(protagonist, other_task)
    with pytest.raises(FileNotFoundError, match="no checkpoint in"):
        AdversarialTrainer.load("/nonexistent/run", env="Pendulum")


def test_models_that_do_not_fit_one_shared_env_are_refused() -> None:
    _, adversary = models()
    two_envs = UACERSAC("MlpPolicy", make_vec_env(lambda: ProtagonistView("Pendulum"), n_envs=2), **TINY)
    with pytest.raises(
        ValueError,
        match=r"the protagonist must learn on one environment \(a DummyVecEnv of one "
        r"ProtagonistView\), got a DummyVecEnv of 2 envs: the trainer runs one env per agent",
    ):
        AdversarialTrainer(two_envs, adversary)
    normalized = VecNormalize(make_vec_env(lambda: ProtagonistView("Pendulum"), n_envs=1))
    with pytest.raises(
        ValueError, match=r"got a VecNormalize \(VecEnv wrappers such as VecNormalize are not"
    ):
        AdversarialTrainer(UACERSAC("MlpPolicy", normalized, **TINY), adversary)
    view = ProtagonistView("Pendulum")
    for wrapped_view in (
        gym.wrappers.NormalizeObservation(view),
        gym.wrappers.RescaleAction(view, -0.5, 0.5),
    ):
        wrapped = UACERSAC("MlpPolicy", wrapped_view, **TINY)
        with pytest.raises(
            ValueError,
            match=rf"the protagonist's ProtagonistView is wrapped in {type(wrapped_view).__name__}, which "
            "changes its observations or actions: as the other agent's frozen opponent",
        ):
            AdversarialTrainer(wrapped, adversary)
    rewards = gym.wrappers.TransformReward(ProtagonistView("Pendulum", horizon=HORIZON), lambda r: r / 10)
    AdversarialTrainer(
        UACERSAC("MlpPolicy", rewards, **TINY), adversary
    )  # what the opponent sees is the same
    with_temperature = ProtagonistView(lambda: TemperatureEnv(make_shared_env("Pendulum")))
    with pytest.raises(
        ValueError, match=r"observation spaces differ: protagonist Box\(.*\(4,\).*adversary Box"
    ):
        AdversarialTrainer(UACERSAC("MlpPolicy", with_temperature, **TINY), adversary)
    pushing_two_bodies = UACERSAC(
        "MlpPolicy", AdversaryView("InvertedPendulum", bodies=["pole", "cart"]), **TINY
    )
    pendulum = UACERSAC("MlpPolicy", ProtagonistView("InvertedPendulum"), **TINY)
    with pytest.raises(
        ValueError,
        match=r"the adversary's action space Box\(.*\(4,\).* is not the one the protagonist's view expects, "
        r"Box\(.*\(2,\).*\) \(it pushes \('pole', 'cart'\), the protagonist's view \('pole',\)\)",
    ):
        AdversarialTrainer(pendulum, pushing_two_bodies)


def test_any_sb3_off_policy_model_on_either_side() -> None:
    from sb3_contrib import TQC

    protagonist = SAC(
        "MlpPolicy", ProtagonistView("Pendulum", horizon=HORIZON), **{**TINY, "policy_kwargs": {}}
    )
    adversary = TQC(
        "MlpPolicy",
        AdversaryView("Pendulum", horizon=HORIZON),
        learning_starts=30,
        batch_size=16,
        policy_kwargs=dict(net_arch=[16], n_quantiles=5),
    )
    AdversarialTrainer(protagonist, adversary, n_iterations=2, episodes_per_agent=1).learn()
    assert protagonist.num_timesteps == adversary.num_timesteps == 2 * HORIZON
    assert adversary.replay_buffer.size() == 2 * HORIZON


class PhaseLog(BaseCallback):
    """Appends its agent's name to a shared log at the start of each of its phases."""

    def __init__(self, agent: str, log: list[str]) -> None:
        super().__init__()
        self.agent, self.log = agent, log

    def _on_training_start(self) -> None:
        self.log.append(self.agent)

    def _on_step(self) -> bool:
        return True


@pytest.mark.parametrize("adversary_first", [True, False])
def test_adversary_first_orders_the_phases(adversary_first: bool) -> None:
    protagonist, adversary = models(learning_starts=10**6)
    log: list[str] = []
    AdversarialTrainer(
        protagonist,
        adversary,
        n_iterations=2,
        episodes_per_agent=1,
        adversary_first=adversary_first,
        protagonist_callback=PhaseLog("protagonist", log),
        adversary_callback=PhaseLog("adversary", log),
    ).learn()
    first, second = ("adversary", "protagonist") if adversary_first else ("protagonist", "adversary")
    assert log == [first, second, first, second]


@pytest.mark.parametrize("deterministic", [True, False])
def test_the_frozen_opponent_acts_as_deterministic_opponent_says(deterministic: bool) -> None:
    protagonist, adversary = models(learning_starts=10)  # after 10 steps both act with predict()
    log: list[str] = []
    asked: dict[str, set[bool]] = {"protagonist": set(), "adversary": set()}
    for agent, model in (("protagonist", protagonist), ("adversary", adversary)):
        predict = model.predict

        def recording(obs, state=None, episode_start=None, deterministic=False, agent=agent, predict=predict):
            if log and log[-1] != agent:  # asked while the other agent learns: as the frozen opponent
                asked[agent].add(deterministic)
            return predict(obs, state, episode_start, deterministic)

        model.predict = recording
    AdversarialTrainer(
        protagonist,
        adversary,
        n_iterations=2,
        episodes_per_agent=1,
        deterministic_opponent=deterministic,
        protagonist_callback=PhaseLog("protagonist", log),
        adversary_callback=PhaseLog("adversary", log),
    ).learn()
    assert asked == {"protagonist": {deterministic}, "adversary": {deterministic}}


def test_callbacks_of_the_wrong_kind_fail_in_the_constructor() -> None:
    protagonist, adversary = models()
    evaluation = EvalCallback(ProtagonistView("Pendulum", horizon=HORIZON), warn=False)
    with pytest.raises(
        TypeError,
        match=r"callbacks= takes iteration callbacks .* got EvalCallback: it is an SB3 callback.*"
        r"pass it as protagonist_callback=",
    ):
        AdversarialTrainer(protagonist, adversary, callbacks=[evaluation])
    checkpoint = CheckpointEveryIterations("unused")
    with pytest.raises(
        TypeError,
        match=r"adversary_callback= takes SB3 callbacks .* got CheckpointEveryIterations: an "
        "iteration callback goes in callbacks=",
    ):
        AdversarialTrainer(protagonist, adversary, adversary_callback=[evaluation, checkpoint])
    with pytest.raises(TypeError, match=r"protagonist_callback= takes SB3 callbacks .* got function"):
        AdversarialTrainer(protagonist, adversary, protagonist_callback=lambda _locals, _globals: True)
    assert AdversarialTrainer(protagonist, adversary, callbacks=checkpoint).callbacks == [checkpoint]


def test_the_models_own_tensorboard_log_and_verbose_are_honoured(tmp_path: Path, capsys) -> None:
    protagonist, adversary = models()
    protagonist.tensorboard_log = str(tmp_path / "tb")
    adversary.verbose = 1
    AdversarialTrainer(protagonist, adversary, n_iterations=1, episodes_per_agent=1).learn()
    assert list((tmp_path / "tb" / "protagonist_1").glob("events.out.tfevents.*"))
    out = capsys.readouterr().out
    assert out.count("phase_return") == 1  # the adversary's table of its one phase, not the protagonist's


def test_a_resumed_run_keeps_checkpointing_and_logging(tmp_path: Path) -> None:
    class StopAfterOne(IterationCallback):  # as a run killed after its first checkpoint
        def on_iteration_end(self, trainer, iteration):
            return iteration < 1

    checkpoints = CheckpointEveryIterations(str(tmp_path / "run"))
    first = trainer(n_iterations=3, callbacks=[checkpoints, StopAfterOne()], log_folder=tmp_path / "logs")
    first.learn()
    with pytest.warns(UserWarning, match=r"the run's callbacks StopAfterOne cannot be rebuilt"):
        resumed = AdversarialTrainer.load(tmp_path / "run", env=_pendulum)  # the README's recipe
    assert resumed.log_folder == tmp_path / "logs" and len(resumed.callbacks) == 1
    resumed.learn()
    state = json.loads(
        (tmp_path / "run" / (tmp_path / "run" / "LATEST").read_text() / "trainer.json").read_text()
    )
    assert state["iteration"] == 3  # checkpointed after iterations 2 and 3
    rows = (tmp_path / "logs" / "protagonist" / "progress_resumed_1.csv").read_text().splitlines()
    assert [row.split(",")[rows[0].split(",").index("iteration/n")] for row in rows[1:]] == ["2", "3"]
    with pytest.warns(UserWarning, match=r"the run had CheckpointEveryIterations, which the callbacks "
                      r"given to load\(\) replace: add it to them to keep checkpointing"):  # fmt: skip
        again = AdversarialTrainer.load(tmp_path / "run", env=_pendulum, callbacks=[], log_folder=None)
    assert again.callbacks == [] and again.log_folder is None  # given arguments win over the saved ones


def test_the_trainers_flags_seed_callbacks_and_formats_are_checked_when_made(tmp_path: Path) -> None:
    for name, value in (("adversary_first", "no"), ("deterministic_opponent", "yes")):
        with pytest.raises(ValueError, match=rf"^{name} must be True or False, got '{value[0]}\w+'$"):
            trainer(**{name: value})
    for seed in (-1, 1.5):
        with pytest.raises(ValueError, match=rf"^seed must be an integer >= 0, got {seed}$"):
            AdversarialTrainer(*models(), seed=seed)
    run = trainer(callbacks=None, log_folder=tmp_path, log_formats="csv")  # not the formats c, s, v
    assert run.callbacks == [] and run.log_formats == ("csv",)
    assert (tmp_path / "protagonist" / "progress.csv").is_file()


def test_views_of_one_task_set_up_differently_are_refused() -> None:
    planar = UACERSAC("MlpPolicy", ProtagonistView("InvertedPendulum"), **TINY)
    ground = UACERSAC("MlpPolicy", AdversaryView("InvertedPendulum", force_axes=("x", "y")), **TINY)
    with pytest.raises(
        ValueError, match=r"on InvertedPendulum set up differently: force_axes \['x', 'z'\] vs"
    ):
        AdversarialTrainer(planar, ground)  # the same action sizes, another force
    protagonist = UACERSAC("MlpPolicy", ProtagonistView("Pendulum", horizon=HORIZON), **TINY)
    for setting, value in (("max_force", 3.0), ("horizon", HORIZON + 1)):
        options = {"horizon": HORIZON, setting: value}
        adversary = UACERSAC("MlpPolicy", AdversaryView("Pendulum", **options), **TINY)
        with pytest.raises(
            ValueError, match=rf"on Pendulum set up differently: {setting} \S+ vs {value}; make"
        ):
            AdversarialTrainer(protagonist, adversary)


def test_load_keeps_the_runs_task_and_settings(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    trainer(n_iterations=1, callbacks=[CheckpointEveryIterations(folder)]).learn()
    with pytest.raises(
        ValueError, match=r"was trained on Pendulum with max_force 0.5, the env given to load\(\) has 5.0"
    ):
        AdversarialTrainer.load(
            folder, env=lambda: make_shared_env("Pendulum", horizon=HORIZON, max_force=5.0)
        )
    with pytest.raises(
        ValueError,
        match=r"was trained on Pendulum, the env given to load\(\) is Swinging: load it with the run's task",
    ):
        AdversarialTrainer.load(
            folder, env=lambda: make_shared_env("Pendulum", horizon=HORIZON, task_name="Swinging")
        )
    with pytest.raises(
        ValueError, match=r"^episodes_per_agent is the run's own setting \(1 in .*\): a resumed run"
    ):
        AdversarialTrainer.load(folder, env=_pendulum, episodes_per_agent=3)
    assert AdversarialTrainer.load(folder, env=_pendulum, n_iterations=5).n_iterations == 5
    (folder / (folder / "LATEST").read_text() / "trainer.json").write_text("{torn")
    with pytest.raises(ValueError, match=r"checkpoint-000001-\w+ is not a readable checkpoint: Expecting"):
        AdversarialTrainer.load(folder, env=_pendulum)


def test_a_moved_run_resumes_into_its_new_folder(tmp_path: Path) -> None:
    """The checkpoint records absolute paths; a run moved (scratch to project storage) must not write
    into its old place when resumed with the saved callbacks and log folder."""
    old, new = tmp_path / "scratch" / "run", tmp_path / "project" / "run"
    first = trainer(
        n_iterations=1,
        callbacks=[CheckpointEveryIterations(str(old / "checkpoint"))],
        log_folder=old / "logs",
    )
    with first:
        first.learn()
    new.parent.mkdir()
    old.rename(new)
    resumed = AdversarialTrainer.load(new / "checkpoint", env=_pendulum, n_iterations=2)
    assert resumed.log_folder == new / "logs"
    with resumed:
        resumed.learn()
    assert not old.exists()
    assert (new / "checkpoint" / "LATEST").read_text().startswith("checkpoint-000002-")
    assert (new / "logs" / "protagonist" / "progress_resumed_1.csv").is_file()


@pytest.mark.parametrize(
    ("method", "message"),
    [
        (["rarl"], r"^method must be a name \(str\) or an AdversarialMethod instance such as RARL\(\), got \['rarl'\]; "
         r"allowed names: cat, mixedne-ld, qarl, rarl, sac$"),
        (RARL, r"^method must be a name \(str\) or an AdversarialMethod instance, got the class <class "
         r"'sb3_uacer.adversarial.methods.RARL'>: pass an instance, e.g. RARL\(\)$"),
    ],
)  # fmt: skip
def test_a_method_that_is_neither_a_name_nor_an_instance_is_refused_by_name(
    method: object, message: str
) -> None:
    with pytest.raises(TypeError, match=message):
        trainer(n_iterations=1, method=method)


def test_method_kwargs_that_are_no_mapping_are_refused_by_name() -> None:
    with pytest.raises(
        TypeError,
        match=r"^method_kwargs must be a mapping \(dict\) of keyword arguments \(str keys\) or None, got \[0.5\]$",
    ):
        trainer(n_iterations=1, method="qarl", method_kwargs=[0.5])
