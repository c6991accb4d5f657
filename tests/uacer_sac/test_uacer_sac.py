"""UACERSAC behaves like SB3's SAC and its gradient step uses the ensemble aggregate."""

import csv
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import LinearSchedule

from sb3_uacer import UACERSAC
from sb3_uacer.adversarial import MixedNEActor, MixedNELD
from sb3_uacer.common.aggregation import make_aggregation
from sb3_uacer.common.policies import ActorChoicePolicy
from sb3_uacer.uacer_sac import UACERPolicy

TINY = dict(net_arch=[16, 16], n_critics=3)


def make_model(**kwargs) -> UACERSAC:
    kwargs.setdefault("policy_kwargs", TINY)
    kwargs.setdefault("learning_starts", 32)
    kwargs.setdefault("batch_size", 32)
    kwargs.setdefault("seed", 0)
    return UACERSAC("MlpPolicy", kwargs.pop("env", "Pendulum-v1"), **kwargs)


def test_is_an_sb3_off_policy_algorithm_with_paper_defaults() -> None:
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    model = UACERSAC("MlpPolicy", "Pendulum-v1")
    assert isinstance(model, OffPolicyAlgorithm)
    assert model.critic.n_critics == 5 and model.critic_target.n_critics == 5
    assert model.policy.net_arch == [256, 256, 256]
    assert [w.shape for w in model.critic.q_networks.weights] == [(5, 4, 256), (5, 256, 256), (5, 256, 256)]
    assert model.policy.diversity and model.aggregation == make_aggregation("tdu")
    actor_linears = [m for m in model.actor.latent_pi if isinstance(m, th.nn.Linear)]
    assert [m.out_features for m in actor_linears] == [256, 256, 256]


def fixed_critic(model: UACERSAC, values: list[float]) -> None:
    """Make every online and target critic k output the constant values[k]."""
    with th.no_grad():
        for p in model.critic.parameters():
            p.zero_()
        model.critic.q_networks.out_bias.copy_(th.tensor(values).view(-1, 1))
    model.critic_target.load_state_dict(model.critic.state_dict())


@pytest.mark.parametrize(
    ("aggregation", "progress"), [("tdu", 0.4), ("tdu", 0.0), ("min", 0.5), ("mean", 0.2)]
)
def test_target_and_actor_loss_use_the_aggregate(aggregation: str, progress: float) -> None:
    values = [1.0, 2.0, 4.0]
    reward, gamma, alpha, log_prob = 0.5, 0.9, 0.1, -1.3
    model = make_model(
        aggregation=aggregation, gamma=gamma, ent_coef=alpha, learning_rate=0.0, qf_learning_rate=0.0
    )
    model.set_logger(configure(None, []))
    fixed_critic(model, values)
    for _ in range(40):
        model.replay_buffer.add(
            np.zeros((1, 3)), np.ones((1, 3)), np.zeros((1, 1)), np.array([reward]), np.array([False]), [{}]
        )
    batch = 32
    fixed_action = th.zeros(batch, 1, requires_grad=True)
    model.actor.action_log_prob = lambda obs: (fixed_action, th.full((obs.shape[0],), log_prob))
    model.set_training_progress(progress)
    model.train(gradient_steps=1, batch_size=batch)
    model._record_train_stats()

    q = np.array(values)
    std = q.std(ddof=1)
    beta = {"tdu": 0.85 * math.exp(-3 * progress) + 0.15, "mean": 0.0}.get(aggregation)
    aggregate = q.min() if aggregation == "min" else q.mean() + beta * std
    target = reward + gamma * (aggregate - alpha * log_prob)
    logged = model.logger.name_to_value
    assert logged["train/critic_loss"] == pytest.approx(0.5 * ((q - target) ** 2).sum(), rel=1e-5)
    assert logged["train/actor_loss"] == pytest.approx(alpha * log_prob - aggregate, rel=1e-5)
    assert logged["train/q_mean"] == pytest.approx(q.mean(), rel=1e-6)
    assert logged["train/q_target_std"] == pytest.approx(std, rel=1e-5)
    assert logged["train/ent_coef"] == pytest.approx(alpha)
    if beta is None:
        assert "train/beta" not in logged  # min has no beta: no NaN in the logs
    else:
        assert logged["train/beta"] == pytest.approx(beta)


def test_diversity_on_draws_activations_and_off_is_all_relu() -> None:
    diverse = make_model(policy_kwargs=dict(net_arch=[16, 16, 16], n_critics=5))
    drawn = diverse.policy.critic_activations
    assert len(drawn) == 5 and all(len(row) == 3 for row in drawn)
    assert len({name for row in drawn for name in row}) > 1
    assert len({tuple(row) for row in drawn}) > 1
    assert diverse.critic_target.q_networks.activations == diverse.critic.q_networks.activations == drawn
    plain = make_model(policy_kwargs=dict(net_arch=[16, 16, 16], n_critics=5, diversity=False))
    assert plain.policy.critic_activations is None
    assert plain.critic.q_networks.activations is None
    assert isinstance(plain.critic.q_networks.activation, th.nn.ReLU)


def test_diversity_draw_is_reproducible_under_a_seed() -> None:
    kwargs = dict(policy_kwargs=dict(net_arch=[16, 16, 16], n_critics=6))
    first, again, other = (
        make_model(seed=3, **kwargs),
        make_model(seed=3, **kwargs),
        make_model(seed=4, **kwargs),
    )
    assert first.policy.critic_activations == again.policy.critic_activations
    assert first.policy.critic_activations != other.policy.critic_activations
    for a, b in zip(first.critic.parameters(), again.critic.parameters(), strict=True):
        assert th.equal(a, b)


def test_save_load_restores_everything(tmp_path: Path) -> None:
    model = make_model(
        learning_rate=1e-4,
        qf_learning_rate=3e-4,
        ent_coef="auto_0.005",
        aggregation="pessimism-inc",
        policy_kwargs=dict(net_arch=[16, 16], n_critics=4),
    )
    model.learn(64)
    model.set_training_progress(0.3)
    model.save(tmp_path / "model")
    loaded = UACERSAC.load(tmp_path / "model", env=gym.make("Pendulum-v1"))

    assert loaded.policy.critic_activations == model.policy.critic_activations
    assert loaded.aggregation == model.aggregation and loaded.beta == pytest.approx(0.3)
    assert loaded.training_progress == pytest.approx(0.3)
    assert loaded.qf_lr_schedule(1.0) == pytest.approx(3e-4) and loaded.lr_schedule(1.0) == pytest.approx(
        1e-4
    )
    obs = th.randn(7, 3)
    actions = th.rand(7, 1) * 2 - 1
    th.testing.assert_close(loaded.critic(obs, actions), model.critic(obs, actions))
    th.testing.assert_close(loaded.critic_target(obs, actions), model.critic_target(obs, actions))
    np_obs = obs.numpy()
    np.testing.assert_array_equal(
        loaded.predict(np_obs, deterministic=True)[0], model.predict(np_obs, deterministic=True)[0]
    )
    assert th.equal(loaded.log_ent_coef, model.log_ent_coef)
    critic_state = loaded.critic.optimizer.state_dict()["state"]
    assert th.equal(critic_state[0]["exp_avg"], model.critic.optimizer.state_dict()["state"][0]["exp_avg"])
    loaded.learn(40, reset_num_timesteps=False)
    assert loaded.num_timesteps == 104


def test_initial_temperature_and_separate_learning_rates() -> None:
    model = make_model(
        learning_rate=1e-4, qf_learning_rate=3e-4, ent_coef_learning_rate=2e-4, ent_coef="auto_0.005"
    )
    assert th.exp(model.log_ent_coef).item() == pytest.approx(0.005)
    model.learn(40)
    assert model.actor.optimizer.param_groups[0]["lr"] == pytest.approx(1e-4)
    assert model.critic.optimizer.param_groups[0]["lr"] == pytest.approx(3e-4)
    assert model.ent_coef_optimizer.param_groups[0]["lr"] == pytest.approx(2e-4)
    assert model.target_entropy == -1.0


def test_continuation_keeps_counting() -> None:
    model = make_model()
    model.learn(50)
    updates = model._n_updates
    model.learn(30, reset_num_timesteps=False)
    assert model.num_timesteps == 80
    assert model._n_updates == updates + 30


def test_progress_follows_learn_or_the_external_driver() -> None:
    model = make_model(learning_rate=LinearSchedule(1e-3, 1e-4, 1.0))
    model.learn(100)
    assert model.training_progress == pytest.approx(1.0, abs=0.02)
    model.set_training_progress(0.25)
    model.learn(40, reset_num_timesteps=False)  # a short call must not move the global schedule
    assert model.training_progress == pytest.approx(0.25)
    assert model.beta == pytest.approx(0.85 * math.exp(-0.75) + 0.15)
    assert model.actor.optimizer.param_groups[0]["lr"] == pytest.approx(1e-3 + 0.25 * (1e-4 - 1e-3))
    model.set_training_progress(None)
    model.learn(40)
    assert model.training_progress == pytest.approx(1.0, abs=0.03)
    with pytest.raises(ValueError, match=r"must lie in \[0, 1\], got -0.1"):
        model.set_training_progress(-0.1)


def test_eval_callback_on_a_vectorized_env_with_the_progress_bar_on(tmp_path: Path) -> None:
    env = make_vec_env("Pendulum-v1", n_envs=2, seed=0)
    model = make_model(env=env, verbose=0)
    callback = EvalCallback(
        make_vec_env("Pendulum-v1", n_envs=1),
        eval_freq=30,
        n_eval_episodes=1,
        log_path=str(tmp_path),
        warn=False,
    )
    model.learn(120, callback=callback, progress_bar=True)
    assert model.num_timesteps == 120
    evaluations = np.load(tmp_path / "evaluations.npz")
    assert evaluations["results"].shape == (2, 1)  # 60 calls, one evaluation every 30


def test_logger_writes_the_ensemble_statistics(tmp_path: Path) -> None:
    model = make_model(tensorboard_log=None)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(400, log_interval=1)
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in [
        "beta",
        "q_target_std",
        "q_mean",
        "critic_loss",
        "actor_loss",
        "ent_coef",
        "qf_learning_rate",
    ]:
        assert f"train/{key}" in header


class DictObs(gym.ObservationWrapper):
    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.observation_space = gym.spaces.Dict({"state": env.observation_space})

    def observation(self, observation: np.ndarray) -> dict:
        return {"state": observation}


def test_multi_input_policy() -> None:
    model = UACERSAC(
        "MultiInputPolicy",
        DictObs(gym.make("Pendulum-v1")),
        learning_starts=16,
        batch_size=16,
        policy_kwargs=TINY,
    )
    model.learn(40)
    assert model.predict({"state": np.zeros(3, dtype=np.float32)})[0].shape == (1,)


def test_bad_input_gets_clear_errors() -> None:
    with pytest.raises(ValueError, match=r"n_critics must be an integer >= 2 .* got 1"):
        make_model(policy_kwargs=dict(n_critics=1))
    with pytest.raises(ValueError, match=r"unknown aggregation 'max'; allowed:"):
        make_model(aggregation="max")
    with pytest.raises(ValueError, match=r"beta0 \+ beta_min = 1"):
        make_model(aggregation_kwargs=dict(beta0=0.5, beta_min=0.15))
    with pytest.raises(
        ValueError, match=r"continuous \(gymnasium.spaces.Box\) action space, got Discrete\(2\)"
    ):
        UACERSAC("MlpPolicy", "CartPole-v1")
    with pytest.raises(ValueError, match=r"critic activations must hold 3 lists \(one per member\)"):
        make_model(policy_kwargs=dict(net_arch=[8], n_critics=3, critic_activations=[["relu"]]))
    with pytest.raises(ValueError, match=r"unknown critic activations \['gelu'\]"):
        make_model(policy_kwargs=dict(net_arch=[8], n_critics=2, critic_activations=[["relu"], ["gelu"]]))
    with pytest.raises(ValueError, match=r"diversity must be True or False, got 'yes'"):
        make_model(policy_kwargs=dict(net_arch=[8], n_critics=2, diversity="yes"))
    for noise in (-1.0, math.nan, True):
        with pytest.raises(ValueError, match=rf"init_noise must be a finite number >= 0, got {noise!r}"):
            make_model(policy_kwargs=dict(net_arch=[8], n_critics=2, init_noise=noise))
    with pytest.raises(
        ValueError, match=r"ent_coef_learning_rate must be a finite number >= 0, got -1.0 at the start"
    ):
        make_model(ent_coef_learning_rate=lambda progress_remaining: -progress_remaining)


def test_policy_warmup_acts_with_the_policy_before_learning_starts() -> None:
    model = make_model(uniform_warmup=False, learning_starts=1000)
    model.learn(1)  # sets _last_obs
    model.predict = lambda obs, deterministic=False: (np.full((1, 1), 0.123, dtype=np.float32), None)
    actions, _ = model._sample_action(model.learning_starts)
    np.testing.assert_allclose(actions, 0.123, rtol=1e-6)
    uniform = make_model(learning_starts=1000)
    uniform.learn(1)
    uniform.predict = model.predict
    assert not np.allclose(uniform._sample_action(uniform.learning_starts)[0], 0.123)


def test_actor_learning_starts_delays_actor_and_temperature() -> None:
    model = make_model(actor_learning_starts=200, learning_starts=32)
    actor_before = [p.detach().clone() for p in model.actor.parameters()]
    critic_before = [p.detach().clone() for p in model.critic.parameters()]
    log_ent_before = model.log_ent_coef.detach().clone()
    model.learn(150)  # buffer holds < 200 transitions: critics learn, actor and temperature wait
    assert all(th.equal(a, b) for a, b in zip(actor_before, model.actor.parameters(), strict=True))
    assert th.equal(log_ent_before, model.log_ent_coef.detach())
    assert not all(th.equal(a, b) for a, b in zip(critic_before, model.critic.parameters(), strict=True))
    model.learn(100, reset_num_timesteps=False)
    assert not all(th.equal(a, b) for a, b in zip(actor_before, model.actor.parameters(), strict=True))


def test_q1_forward_is_the_first_critic_as_in_sb3() -> None:
    model = make_model()
    obs, actions = th.randn(7, 3), th.rand(7, 1) * 2 - 1
    q1 = model.critic.q1_forward(obs, actions)
    assert q1.shape == SAC("MlpPolicy", "Pendulum-v1").critic.q1_forward(obs, actions).shape == (7, 1)
    th.testing.assert_close(q1[:, 0], model.critic(obs, actions)[0])


def test_weights_copied_into_another_model_bring_their_critics_activations(tmp_path: Path) -> None:
    trained, fresh = make_model(seed=0), make_model(seed=1)
    trained.learn(64)
    assert fresh.policy.critic_activations != trained.policy.critic_activations  # drawn per model
    obs, actions = th.randn(7, 3), th.rand(7, 1) * 2 - 1
    for critic in ("critic", "critic_target"):  # runs fresh's critics, caching their own activation runs
        assert not th.allclose(getattr(fresh, critic)(obs, actions), getattr(trained, critic)(obs, actions))
        assert getattr(fresh, critic).q_networks._plans  # the cache the copied activations must replace
    fresh.set_parameters(trained.get_parameters())
    assert fresh.policy.critic_activations == trained.policy.critic_activations
    for critic in ("critic", "critic_target"):
        expected = getattr(trained, critic)(obs, actions)
        th.testing.assert_close(getattr(fresh, critic)(obs, actions), expected)
        with th.no_grad():  # the in-place activation path reads the same cached runs
            th.testing.assert_close(getattr(fresh, critic)(obs, actions), expected)
    assert fresh.policy_kwargs["critic_activations"] == trained.policy.critic_activations  # saved with it
    fresh.save(tmp_path / "fresh")
    reloaded = UACERSAC.load(tmp_path / "fresh")
    th.testing.assert_close(reloaded.critic(obs, actions), trained.critic(obs, actions))


def test_weights_saved_before_the_activations_were_still_load() -> None:
    trained, fresh = make_model(seed=0), make_model(seed=0)
    params = trained.get_parameters()
    for critic in ("critic", "critic_target"):
        del params["policy"][f"{critic}.q_networks.activation_codes"]
    fresh.set_parameters(params, exact_match=True)
    obs, actions = th.randn(7, 3), th.rand(7, 1) * 2 - 1
    th.testing.assert_close(fresh.critic(obs, actions), trained.critic(obs, actions))


def test_weights_of_diverse_critics_do_not_load_into_uniform_ones() -> None:
    diverse = make_model()
    uniform = make_model(policy_kwargs={**TINY, "diversity": False})
    refusal = (
        r"one activation per member and layer \(diversity=True\), this ensemble has one activation for "
        r"all members \(diversity=False\): build the model with diversity=True to load them"
    )
    with pytest.raises(RuntimeError, match=refusal):
        uniform.set_parameters(diverse.get_parameters())
    with pytest.raises(RuntimeError, match=r"build the model with diversity=False to load them"):
        diverse.set_parameters(uniform.get_parameters())


def test_the_policy_alone_saves_and_loads_as_an_sb3_policy(tmp_path: Path) -> None:
    """``model.policy.save`` / ``Policy.load`` (SB3's way to ship a policy without the algorithm) rebuild
    the drawn critic activations, the initialisation settings and, for ``ActorChoicePolicy``, the actor."""
    model = make_model(policy_kwargs=dict(net_arch=[16, 16], n_critics=3, init_noise=0.3))
    model.learn(40)
    model.policy.save(tmp_path / "policy.pth")
    loaded = UACERPolicy.load(tmp_path / "policy.pth")
    assert loaded.critic_activations == model.policy.critic_activations
    assert (loaded.diversity, loaded.init_noise, loaded.critic.n_critics) == (True, 0.3, 3)
    expected = model.policy.state_dict()
    assert all(th.equal(value, expected[name]) for name, value in loaded.state_dict().items())
    obs = np.random.default_rng(0).uniform(-1, 1, (5, 3)).astype(np.float32)
    np.testing.assert_array_equal(
        loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )

    sac = SAC(
        ActorChoicePolicy,
        "Pendulum-v1",
        policy_kwargs={**MixedNELD.policy_kwargs("protagonist"), "net_arch": [16]},
    )
    sac.policy.save(tmp_path / "mixedne.pth")
    actor = ActorChoicePolicy.load(tmp_path / "mixedne.pth").actor
    assert type(actor) is MixedNEActor and type(actor.optimizer) is type(sac.actor.optimizer)
    np.testing.assert_array_equal(
        ActorChoicePolicy.load(tmp_path / "mixedne.pth").predict(obs, deterministic=True)[0],
        sac.predict(obs, deterministic=True)[0],
    )


def test_load_resolves_an_aggregation_name_override(tmp_path: Path) -> None:
    make_model().save(tmp_path / "model")
    loaded = UACERSAC.load(tmp_path / "model", aggregation="pessimism-dec")
    assert loaded.aggregation == make_aggregation("pessimism-dec")
    loaded = UACERSAC.load(
        tmp_path / "model", aggregation="tdu", aggregation_kwargs=dict(beta0=0.9, beta_min=0.1)
    )
    assert loaded.aggregation == make_aggregation("tdu", beta0=0.9, beta_min=0.1)


def test_load_gives_a_new_aggregation_its_own_kwargs(tmp_path: Path) -> None:
    make_model(aggregation_kwargs=dict(beta0=0.9, beta_min=0.1)).save(tmp_path / "model")
    loaded = UACERSAC.load(tmp_path / "model", aggregation="mean")  # not with TDU's saved beta0
    assert loaded.aggregation == make_aggregation("mean") and loaded.aggregation_kwargs is None
    with pytest.raises(
        ValueError,
        match=r"aggregation_kwargs \{'beta0': 0.5, 'beta_min': 0.5\} given to "
        r"load\(\) without aggregation: .* e.g. load\(path, aggregation='tdu'",
    ):
        UACERSAC.load(tmp_path / "model", aggregation_kwargs=dict(beta0=0.5, beta_min=0.5))


def test_actor_learning_starts_counts_env_steps_as_learning_starts() -> None:
    model = make_model(env=make_vec_env("Pendulum-v1", n_envs=4, seed=0), actor_learning_starts=200)
    actor_before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(160)  # 160 env steps (40 buffer rows of 4): the actor waits
    assert all(th.equal(a, b) for a, b in zip(actor_before, model.actor.parameters(), strict=True))
    model.learn(60, reset_num_timesteps=False)  # 220 env steps, only 55 rows: the actor learns
    assert not all(th.equal(a, b) for a, b in zip(actor_before, model.actor.parameters(), strict=True))


def test_ent_coef_loss_is_logged_as_sb3_sac_does(tmp_path: Path) -> None:
    logged = {}
    for name, ent_coef in (("learned", "auto"), ("fixed", 0.1)):
        model = make_model(ent_coef=ent_coef, actor_learning_starts=60)
        model.set_logger(configure(str(tmp_path / name), ["csv"]))
        model.learn(100)
        model.dump_logs()
        logged[name] = (tmp_path / name / "progress.csv").read_text().splitlines()[0].split(",")
    assert "train/ent_coef_loss" in logged["learned"] and "train/critic_loss" in logged["fixed"]
    assert "train/ent_coef_loss" not in logged["fixed"]  # SB3 logs it only when the coefficient is learned


def test_ent_coef_loss_is_the_mean_of_the_temperature_losses() -> None:
    model = make_model(ent_coef="auto_0.5", learning_rate=0.0, learning_starts=32)
    model.set_logger(configure(None, []))
    for _ in range(40):
        model.replay_buffer.add(
            np.zeros((1, 3)), np.ones((1, 1)), np.zeros((1, 1)), np.zeros(1), np.array([False]), [{}]
        )
    log_prob, fixed_action = -0.4, th.zeros(32, 1, requires_grad=True)
    model.actor.action_log_prob = lambda obs: (fixed_action, th.full((obs.shape[0],), log_prob))
    model.num_timesteps = 40
    model.train(gradient_steps=3, batch_size=32)
    model._record_train_stats()
    expected = -math.log(0.5) * (log_prob + model.target_entropy)  # lr 0: log alpha stays log 0.5
    assert model.logger.name_to_value["train/ent_coef_loss"] == pytest.approx(expected, rel=1e-5)


class _ProgressHalfway(BaseCallback):
    """Records the model's training progress at the 50th step of a ``learn(100)``."""

    def __init__(self) -> None:
        super().__init__()
        self.progress = float("nan")

    def _on_step(self) -> bool:
        if self.n_calls == 50:
            self.progress = self.model.training_progress
        return True


def test_saved_model_does_not_keep_the_drivers_progress(tmp_path: Path) -> None:
    model = make_model(learning_rate=LinearSchedule(1e-3, 1e-4, 1.0))
    model.set_training_progress(1.0)  # as the adversarial trainer leaves it after its last iteration
    model.learn(40, reset_num_timesteps=False)
    model.save(tmp_path / "model")
    loaded = UACERSAC.load(tmp_path / "model", env=gym.make("Pendulum-v1"))
    assert loaded._progress_override is None
    loaded.learn(100, callback=(halfway := _ProgressHalfway()))
    assert halfway.progress == pytest.approx(0.5, abs=0.02)  # a fresh learn() follows its own budget


def test_fresh_learn_drops_the_drivers_progress() -> None:
    model = make_model()
    model.set_training_progress(1.0)
    model.learn(100, callback=(halfway := _ProgressHalfway()))
    assert halfway.progress == pytest.approx(0.5, abs=0.02)
    assert model.training_progress == pytest.approx(1.0, abs=0.02)
    assert model.beta == pytest.approx(0.85 * math.exp(-3 * model.training_progress) + 0.15)
    model.set_training_progress(0.25)
    model.learn(40, reset_num_timesteps=False)  # a continuation keeps the driver's value
    assert model.training_progress == pytest.approx(0.25)


@pytest.mark.parametrize("algo", [UACERSAC, SAC])
def test_training_mode_walks_the_modules_only_when_it_changes(
    algo: type, monkeypatch: pytest.MonkeyPatch
) -> None:
    policy_class = ActorChoicePolicy if algo is SAC else "MlpPolicy"
    model = algo(
        policy_class, "Pendulum-v1", learning_starts=0, batch_size=8, policy_kwargs=dict(net_arch=[8])
    )
    model.learn(10)
    policy, obs = model.policy, np.zeros(3, dtype=np.float32)
    trained = [*policy.actor.modules(), *policy.critic.modules()]
    policy.set_training_mode(False)
    walks: list[bool] = []
    train = th.nn.Module.train
    monkeypatch.setattr(
        th.nn.Module, "train", lambda module, mode=True: walks.append(mode) or train(module, mode)
    )
    policy.set_training_mode(True)
    assert walks == [True] * len(trained) and all(module.training for module in trained)
    walks.clear()
    policy.set_training_mode(True)
    model.predict(obs)  # to eval mode: a walk
    model.predict(obs)  # in eval mode already: none
    assert walks == [False] * len(trained) and not any(module.training for module in trained)
    policy.actor.latent_pi.train(True)  # a module put in training mode by hand is put back, as SB3 does
    model.predict(obs)
    assert not any(module.training for module in trained)


class _DumpEvery(BaseCallback):
    """Dumps the logger every ``every`` steps (as EvalCallback does) and keeps what each dump held."""

    def __init__(self, every: int) -> None:
        super().__init__()
        self.every = every
        self.seen: list[dict[str, float]] = []

    def _on_step(self) -> bool:
        if self.n_calls % self.every == 0:
            self.seen.append(dict(self.model.logger.name_to_value))
            self.model.logger.dump(self.num_timesteps)
        return True


def test_every_dump_and_callback_sees_the_training_statistics(tmp_path: Path) -> None:
    """Not only dump_logs: EvalCallback's dump, a callback's own, with log_interval=None (as SB3's SAC)."""
    model = make_model(learning_starts=60)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    callback = _DumpEvery(50)
    model.learn(200, callback=callback, log_interval=None)
    with (tmp_path / "progress.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 3  # the dump at step 50, before learning starts at 60, had nothing to write
    assert all(row["train/critic_loss"] and row["train/ent_coef"] for row in rows)
    assert [("train/actor_loss" in seen) for seen in callback.seen] == [False, True, True, True]


def test_the_statistics_are_means_since_the_last_dump_logs(tmp_path: Path) -> None:
    """Recorded after each train(): the mean of every gradient step since dump_logs, not the last call's."""
    model = make_model(ent_coef="auto", learning_rate=1e-2)
    model.set_logger(configure(None, []))
    model.learn(40)  # fills the buffer past learning_starts
    model.dump_logs()
    coefficients = []
    for _ in range(5):
        coefficients.append(math.exp(model.log_ent_coef.item()))  # the step's coefficient, before its update
        model.train(gradient_steps=1, batch_size=32)
    assert model.logger.name_to_value["train/ent_coef"] == pytest.approx(np.mean(coefficients), rel=1e-6)
    model.dump_logs()
    coefficient = math.exp(model.log_ent_coef.item())
    model.train(gradient_steps=1, batch_size=32)
    assert model.logger.name_to_value["train/ent_coef"] == pytest.approx(coefficient, rel=1e-6)
    assert model._n_stat_steps == 1
    model.learn(1)  # a fresh learn() (its step count reset: no training yet) drops the pending means
    assert model._n_stat_steps == 0


@pytest.mark.parametrize("stream", [False, True])
def test_load_with_the_policy_kwargs_a_user_gave_keeps_the_drawn_activations(
    tmp_path: Path, stream: bool
) -> None:
    """SB3 refuses policy_kwargs that differ from the saved, which hold the critics' draw as well."""
    model = make_model()
    model.save(tmp_path / "model")
    if stream:
        with (tmp_path / "model.zip").open("rb") as source:
            loaded = UACERSAC.load(source, policy_kwargs=TINY)
    else:
        loaded = UACERSAC.load(tmp_path / "model.zip", policy_kwargs=TINY)
    assert loaded.policy.critic_activations == model.policy.critic_activations
    with pytest.raises(ValueError, match="The specified policy kwargs do not equal the stored policy kwargs"):
        UACERSAC.load(tmp_path / "model", policy_kwargs={**TINY, "n_critics": 4})


def test_load_refuses_kwargs_with_an_aggregation_instance(tmp_path: Path) -> None:
    """As the constructor does: an instance carries its own settings (they were ignored)."""
    make_model().save(tmp_path / "model")
    with pytest.raises(
        ValueError,
        match=r"^aggregation_kwargs \{'beta0': 0.5\} given with the aggregation instance Min\(\), which has its own$",
    ):
        UACERSAC.load(
            tmp_path / "model", aggregation=make_aggregation("min"), aggregation_kwargs={"beta0": 0.5}
        )
