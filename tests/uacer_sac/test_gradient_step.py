"""UACERSAC's gradient step against SB3's SAC and against hand computations.

With ``n_critics=2``, ``aggregation="min"`` and no diversity UACERSAC is SAC, so SB3's ``train()``
is an oracle for every line of the step (target, losses, temperature, Polyak). The fixed fixtures
below then check what SAC cannot: the TDU target over K critics, with online and target critics
that differ, an observation-dependent log-probability and a terminal transition.
"""

import math

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.logger import configure
from torch import nn

from sb3_uacer import UACERSAC
from sb3_uacer.uacer_sac.policies import EnsembleCritic


def copy_sb3_critic(source: nn.Module, target: EnsembleCritic) -> None:
    """SB3's ``nn.Linear`` stacks copied into the ensemble's stacked weights, member k = critic k."""
    ensemble = target.q_networks
    with th.no_grad():
        for k, q_net in enumerate(source.q_networks):
            linears = [m for m in q_net if isinstance(m, nn.Linear)]
            for layer, linear in enumerate(linears[:-1]):
                ensemble.weights[layer][k].copy_(linear.weight.T)
                ensemble.biases[layer][k, 0].copy_(linear.bias)
            ensemble.out_weight[k].copy_(linears[-1].weight)
            ensemble.out_bias[k].copy_(linears[-1].bias)


def sb3_critic_as_ensemble(critic: nn.Module) -> list[th.Tensor]:
    """SB3's critic weights in the ensemble's layout, to compare with ``EnsembleCritic.parameters()``."""
    linears = [[m for m in q_net if isinstance(m, nn.Linear)] for q_net in critic.q_networks]
    n_hidden = len(linears[0]) - 1
    weights = [th.stack([net[layer].weight.T for net in linears]) for layer in range(n_hidden)]
    biases = [th.stack([net[layer].bias.unsqueeze(0) for net in linears]) for layer in range(n_hidden)]
    return [
        *weights,
        *biases,
        th.stack([net[-1].weight for net in linears]),
        th.stack([net[-1].bias for net in linears]),
    ]


def ensemble_tensors(critic: EnsembleCritic) -> list[th.Tensor]:
    ensemble = critic.q_networks
    return [*ensemble.weights, *ensemble.biases, ensemble.out_weight, ensemble.out_bias]


def fill_buffer(model: SAC, n: int = 200) -> None:
    """The same transitions for every model: some terminal, some truncated."""
    rng = np.random.default_rng(0)
    for i in range(n):
        model.replay_buffer.add(
            rng.uniform(-1, 1, (1, 3)).astype(np.float32),
            rng.uniform(-1, 1, (1, 3)).astype(np.float32),
            rng.uniform(-1, 1, (1, 1)).astype(np.float32),
            rng.normal(size=1).astype(np.float32),
            np.array([i % 17 == 5]),
            [{"TimeLimit.truncated": i % 23 == 7}],
        )


def build_pair(**kwargs: object) -> tuple[SAC, UACERSAC]:
    """SB3's SAC and UACERSAC as SAC, same settings and optimizers, UACERSAC holding SAC's weights."""
    common: dict = dict(learning_starts=0, batch_size=32, seed=0, ent_coef="auto_0.1", learning_rate=1e-3)
    common.update(kwargs)
    # The same (unfused) Adam for both: UACERSAC's default is the fused kernel, rounding differently.
    policy_kwargs: dict = dict(net_arch=[16, 16], optimizer_kwargs={})
    sac = SAC("MlpPolicy", "Pendulum-v1", policy_kwargs=policy_kwargs, **common)
    model = UACERSAC(
        "MlpPolicy",
        "Pendulum-v1",
        aggregation="min",
        policy_kwargs=dict(policy_kwargs, n_critics=2, diversity=False),
        **common,
    )
    model.actor.load_state_dict(sac.actor.state_dict())
    copy_sb3_critic(sac.critic, model.critic)
    copy_sb3_critic(sac.critic_target, model.critic_target)
    with th.no_grad():
        model.log_ent_coef.copy_(sac.log_ent_coef)
    for m in (sac, model):
        m.set_logger(configure(None, []))
        fill_buffer(m)
    return sac, model


def max_rel_error(actual: list[th.Tensor], expected: list[th.Tensor]) -> float:
    """The largest ``max |a - e| / max |e|`` over a list of tensors."""
    return max(((a - e).abs().max() / e.abs().max()).item() for a, e in zip(actual, expected, strict=True))


# With gSDE the two runs' fp32 rounding differences pass 1e-5 around step 200 (measured), hence 100.
# Rounding, not a difference of the algorithms: with every tensor in float64 the two agree to 1e-15
# over 300 steps, except a 6e-14 excursion at step 150 (measured 2026-12-17).
@pytest.mark.parametrize(
    ("kwargs", "steps"),
    [({}, 300), ({"n_steps": 3}, 300), ({"use_sde": True}, 100)],
    ids=["1-step", "3-step", "sde"],
)
def test_twin_min_uacer_trains_exactly_like_sb3_sac(kwargs: dict, steps: int) -> None:
    sac, model = build_pair(**kwargs)
    before = dict(
        actor=[p.detach().clone() for p in sac.actor.parameters()],
        critic=[p.detach().clone() for p in sb3_critic_as_ensemble(sac.critic)],
        critic_target=[p.detach().clone() for p in sb3_critic_as_ensemble(sac.critic_target)],
        log_ent_coef=[sac.log_ent_coef.detach().clone()],
    )
    for m in (sac, model):
        np.random.seed(1)  # the replay buffers sample with numpy's global RNG
        th.manual_seed(1)  # the actors sample with torch's
        m.train(gradient_steps=steps, batch_size=32)

    after_sac = dict(
        actor=list(sac.actor.parameters()),
        critic=sb3_critic_as_ensemble(sac.critic),
        critic_target=sb3_critic_as_ensemble(sac.critic_target),
        log_ent_coef=[sac.log_ent_coef],
    )
    after_uacer = dict(
        actor=list(model.actor.parameters()),
        critic=ensemble_tensors(model.critic),
        critic_target=ensemble_tensors(model.critic_target),
        log_ent_coef=[model.log_ent_coef],
    )
    for name, expected in after_sac.items():
        with th.no_grad():
            error = max_rel_error(after_uacer[name], expected)
            moved = max_rel_error(before[name], expected)
        assert error < 1e-5, f"{name}: UACERSAC differs from SAC by {error:.2e}"
        assert moved > 1e-2, f"{name}: training moved it by only {moved:.2e}"


# A fixed problem small enough to compute by hand: Pendulum's spaces (3-d observation, 1-d action),
# K = 3 critics with one hidden unit whose ReLU stays in its linear part, so that member k is
# ``Q_k(s, a) = o_k (w_k . [s, a] + b_k) + c_k``; online and target critics differ.
ONLINE = dict(
    w=[[0.3, -0.2, 0.1, 0.5], [-0.4, 0.1, 0.2, -0.3], [0.2, 0.4, -0.1, 0.2]],
    b=[5.0, 4.0, 6.0],
    o=[1.0, -0.5, 0.8],
    c=[0.2, 1.0, -0.3],
)
TARGET = dict(
    w=[[-0.1, 0.3, 0.2, -0.4], [0.2, -0.3, 0.4, 0.1], [0.5, 0.1, -0.2, 0.3]],
    b=[4.5, 5.5, 3.0],
    o=[0.7, 1.2, -0.4],
    c=[-0.5, 0.3, 0.9],
)
ACTOR_DIRECTION = np.array([0.5, -0.3, 0.2])
GAMMA = 0.9
ALPHA0 = 0.1
ENT_LR = 0.05
TRANSITIONS = {
    "a": dict(obs=[0.3, -0.5, 0.8], action=[0.4], next_obs=[-0.6, 0.2, 0.1], reward=0.7),
    "b": dict(obs=[-0.2, 0.9, -0.4], action=[-0.7], next_obs=[0.5, 0.6, -0.8], reward=-1.2),
}


def q_by_hand(net: dict, obs: np.ndarray, action: np.ndarray) -> np.ndarray:
    x = np.concatenate([obs, action])
    return np.array(net["o"]) * (np.array(net["w"]) @ x + np.array(net["b"])) + np.array(net["c"])


def action_by_hand(obs: np.ndarray) -> np.ndarray:
    return np.tanh(np.array([obs @ ACTOR_DIRECTION]))


def log_prob_by_hand(obs: np.ndarray) -> float:
    return 0.5 + 0.4 * obs[0] - 0.7 * obs[1] + 0.2 * obs[2]


def tdu_by_hand(q: np.ndarray, progress: float) -> float:
    return q.mean() + (0.85 * math.exp(-3 * progress) + 0.15) * q.std(ddof=1)


def set_critic(critic: EnsembleCritic, net: dict) -> None:
    ensemble = critic.q_networks
    with th.no_grad():
        ensemble.weights[0].copy_(th.tensor(net["w"]).unsqueeze(-1))
        ensemble.biases[0].copy_(th.tensor(net["b"]).view(3, 1, 1))
        ensemble.out_weight.copy_(th.tensor(net["o"]).view(3, 1, 1))
        ensemble.out_bias.copy_(th.tensor(net["c"]).view(3, 1))


def stub_actor(model: UACERSAC) -> None:
    """A deterministic actor, a function of each observation row: ``a = tanh(u . s)``, ``log pi`` affine in s."""
    direction = th.tensor(ACTOR_DIRECTION, dtype=th.float32)
    anchor = th.zeros(1, requires_grad=True)  # gives the actor loss a graph to differentiate

    def action_log_prob(obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        actions = th.tanh(obs @ direction).unsqueeze(1) + anchor
        log_prob = 0.5 + 0.4 * obs[:, 0] - 0.7 * obs[:, 1] + 0.2 * obs[:, 2]
        return actions, log_prob

    model.actor.action_log_prob = action_log_prob  # type: ignore[method-assign]


def fixed_model(ent_coef: str | float = ALPHA0, ent_coef_learning_rate: float = 0.0) -> UACERSAC:
    model = UACERSAC(
        "MlpPolicy",
        "Pendulum-v1",
        policy_kwargs=dict(net_arch=[1], n_critics=3, diversity=False),
        gamma=GAMMA,
        tau=0.0,  # the target critics stay TARGET over several steps
        ent_coef=ent_coef,
        learning_rate=0.0,
        qf_learning_rate=0.0,
        ent_coef_learning_rate=ent_coef_learning_rate,
        learning_starts=0,
        seed=0,
    )
    model.set_logger(configure(None, []))
    set_critic(model.critic, ONLINE)
    set_critic(model.critic_target, TARGET)
    stub_actor(model)
    return model


def store(model: UACERSAC, name: str, done: bool, copies: int = 8) -> None:
    """The buffer holds only copies of one transition, so every sampled batch is that transition."""
    model.replay_buffer.reset()
    t = TRANSITIONS[name]
    for _ in range(copies):
        model.replay_buffer.add(
            np.array([t["obs"]]),
            np.array([t["next_obs"]]),
            np.array([t["action"]]),
            np.array([t["reward"]]),
            np.array([done]),
            [{}],
        )


def step_by_hand(name: str, done: bool, progress: float, alpha: float) -> dict[str, float]:
    """The logged statistics of one gradient step on transition ``name``, computed in numpy."""
    t = {key: np.array(value, dtype=np.float64) for key, value in TRANSITIONS[name].items()}
    next_q = q_by_hand(TARGET, t["next_obs"], action_by_hand(t["next_obs"]))
    next_value = tdu_by_hand(next_q, progress) - alpha * log_prob_by_hand(t["next_obs"])
    target = t["reward"] + (0.0 if done else GAMMA * next_value)
    q = q_by_hand(ONLINE, t["obs"], t["action"])
    q_pi = q_by_hand(ONLINE, t["obs"], action_by_hand(t["obs"]))
    return dict(
        critic_loss=0.5 * ((q - target) ** 2).sum(),
        actor_loss=alpha * log_prob_by_hand(t["obs"]) - tdu_by_hand(q_pi, progress),
        q_mean=q.mean(),
        q_target_std=next_q.std(ddof=1),
        ent_coef=alpha,
    )


def logged_statistics(model: UACERSAC) -> dict[str, float]:
    model._record_train_stats()
    return {key.removeprefix("train/"): value for key, value in model.logger.name_to_value.items()}


@pytest.mark.parametrize("progress", [0.0, 0.6])
@pytest.mark.parametrize("done", [False, True], ids=["bootstrap", "terminal"])
@pytest.mark.parametrize("name", ["a", "b"])
def test_td_target_and_losses_equal_the_hand_computation(name: str, done: bool, progress: float) -> None:
    model = fixed_model()
    store(model, name, done)
    model.set_training_progress(progress)
    model.train(gradient_steps=1, batch_size=8)
    logged = logged_statistics(model)
    for key, value in step_by_hand(name, done, progress, ALPHA0).items():
        assert logged[key] == pytest.approx(value, rel=1e-5), key
    if done:  # the target is exactly r: the loss is the members' squared distance to it
        q = q_by_hand(ONLINE, np.array(TRANSITIONS[name]["obs"]), np.array(TRANSITIONS[name]["action"]))
        reward = TRANSITIONS[name]["reward"]
        assert logged["critic_loss"] == pytest.approx(0.5 * ((q - reward) ** 2).sum(), rel=1e-5)


def adam_steps_by_hand(log_alpha: float, gradients: list[float], lr: float) -> float:
    """Adam with torch's defaults (betas 0.9, 0.999, eps 1e-8) on one scalar."""
    m = v = 0.0
    for t, g in enumerate(gradients, start=1):
        m = 0.9 * m + 0.1 * g
        v = 0.999 * v + 0.001 * g * g
        log_alpha -= lr * (m / (1 - 0.9**t)) / (math.sqrt(v / (1 - 0.999**t)) + 1e-8)
    return log_alpha


def temperature_gradient(name: str, target_entropy: float = -1.0) -> float:
    """d/d log(alpha) of ``-(log_alpha (log_pi + target_entropy)).mean()`` on transition ``name``."""
    return -(log_prob_by_hand(np.array(TRANSITIONS[name]["obs"])) + target_entropy)


def test_temperature_takes_adam_steps_on_its_loss() -> None:
    model = fixed_model(ent_coef=f"auto_{ALPHA0}", ent_coef_learning_rate=ENT_LR)
    store(model, "a", done=False)
    model.train(gradient_steps=1, batch_size=8)
    store(model, "b", done=False)
    model.train(gradient_steps=1, batch_size=8)
    gradients = [temperature_gradient("a"), temperature_gradient("b")]
    assert gradients[0] * gradients[1] < 0  # the two steps move log(alpha) in opposite directions
    expected = adam_steps_by_hand(math.log(ALPHA0), gradients, ENT_LR)
    assert model.log_ent_coef.item() == pytest.approx(expected, rel=1e-6)


def test_logged_statistics_are_the_means_over_the_steps() -> None:
    model = fixed_model(ent_coef=f"auto_{ALPHA0}", ent_coef_learning_rate=ENT_LR)
    steps = [("a", False, 0.2), ("b", True, 0.9)]
    for name, done, progress in steps:
        store(model, name, done)
        model.set_training_progress(progress)
        model.train(gradient_steps=1, batch_size=8)
    logged = logged_statistics(model)
    # The step uses the temperature from before its own update: alpha0, then alpha after one Adam step.
    alpha1 = math.exp(adam_steps_by_hand(math.log(ALPHA0), [temperature_gradient("a")], ENT_LR))
    by_hand = [step_by_hand(*steps[0], ALPHA0), step_by_hand(*steps[1], alpha1)]
    for key in by_hand[0]:
        assert logged[key] == pytest.approx((by_hand[0][key] + by_hand[1][key]) / 2, rel=1e-5), key
    assert by_hand[0]["critic_loss"] != pytest.approx(by_hand[1]["critic_loss"], rel=0.1)


def test_actor_learning_starts_holds_actor_and_temperature_still() -> None:
    model = UACERSAC(
        "MlpPolicy",
        "Pendulum-v1",
        policy_kwargs=dict(net_arch=[8], n_critics=3),
        actor_learning_starts=150,
        learning_starts=0,
        batch_size=16,
        seed=0,
    )
    model.set_logger(configure(None, []))
    fill_buffer(model, n=100)
    model.num_timesteps = 100  # the env steps behind the buffer's rows (one env): the two counts agree
    actor, critic = [p.detach().clone() for p in model.actor.parameters()], ensemble_tensors(model.critic)
    critic = [p.detach().clone() for p in critic]
    log_ent_coef = model.log_ent_coef.detach().clone()
    model.train(gradient_steps=3, batch_size=16)
    assert all(th.equal(a, b) for a, b in zip(actor, model.actor.parameters(), strict=True))
    assert th.equal(log_ent_coef, model.log_ent_coef.detach())
    assert not any(th.equal(a, b) for a, b in zip(critic, ensemble_tensors(model.critic), strict=True))
    fill_buffer(model, n=50)
    model.num_timesteps = 150
    model.train(gradient_steps=3, batch_size=16)
    assert not any(th.equal(a, b) for a, b in zip(actor, model.actor.parameters(), strict=True))
    assert not th.equal(log_ent_coef, model.log_ent_coef.detach())


def polyak_model(target_update_interval: int) -> UACERSAC:
    model = UACERSAC(
        "MlpPolicy",
        "Pendulum-v1",
        policy_kwargs=dict(net_arch=[8], n_critics=3),
        tau=0.1,
        target_update_interval=target_update_interval,
        learning_starts=0,
        batch_size=16,
        seed=0,
    )
    model.set_logger(configure(None, []))
    fill_buffer(model, n=64)
    generator = th.Generator().manual_seed(5)
    with th.no_grad():  # a target apart from the online critic, so that the two cannot be confused
        for p in ensemble_tensors(model.critic_target):
            p.add_(0.3 * th.randn(p.shape, generator=generator))
    np.random.seed(2)
    th.manual_seed(2)
    return model


def polyak_by_hand(target: list[th.Tensor], online: list[th.Tensor], tau: float) -> list[th.Tensor]:
    return [(1 - tau) * t + tau * o for t, o in zip(target, online, strict=True)]


def test_polyak_update_moves_the_target_by_tau() -> None:
    model = polyak_model(target_update_interval=1)
    before = [p.detach().clone() for p in ensemble_tensors(model.critic_target)]
    model.train(gradient_steps=1, batch_size=16)
    expected = polyak_by_hand(before, [p.detach() for p in ensemble_tensors(model.critic)], 0.1)
    for actual, wanted in zip(ensemble_tensors(model.critic_target), expected, strict=True):
        th.testing.assert_close(actual.detach(), wanted)


def test_target_update_interval_two_moves_the_target_every_second_step() -> None:
    one_step = polyak_model(target_update_interval=2)
    one_step.train(gradient_steps=1, batch_size=16)  # step 1 updates the target
    after_first = [p.detach().clone() for p in ensemble_tensors(one_step.critic_target)]
    model = polyak_model(target_update_interval=2)  # the same run, three steps
    model.train(gradient_steps=3, batch_size=16)  # step 2 leaves the target, step 3 moves it
    expected = polyak_by_hand(after_first, [p.detach() for p in ensemble_tensors(model.critic)], 0.1)
    for actual, wanted in zip(ensemble_tensors(model.critic_target), expected, strict=True):
        th.testing.assert_close(actual.detach(), wanted)
