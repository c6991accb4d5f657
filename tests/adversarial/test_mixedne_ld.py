"""SAC MixedNE-LD: the mixed action, the adversary's reversed gradient, SGLD actors, delta = 0 outside training."""

import copy
import math

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch as th
from stable_baselines3 import SAC
from torch.distributions import Normal

from sb3_uacer import UACERSAC, AdversarialTrainer
from sb3_uacer.adversarial import MixedNEActor, MixedNELD, PreconditionedSGLD
from sb3_uacer.adversarial.mixedne_ld import REFERENCE_SGLD_KWARGS
from sb3_uacer.common.policies import ActorChoicePolicy
from sb3_uacer.envs import ProtagonistView, make_shared_env

HORIZON = 20
POLICY = {"net_arch": [8], **MixedNELD.policy_kwargs("protagonist")}


def task():
    return make_shared_env("Pendulum", horizon=HORIZON)


def agent(algo: type = UACERSAC, seed: int = 0) -> SAC:
    policy = ActorChoicePolicy if algo is SAC else "MlpPolicy"
    return algo(
        policy,
        ProtagonistView(task),
        seed=seed,
        learning_starts=20,
        batch_size=16,
        policy_kwargs=dict(POLICY),
    )


def test_the_executed_action_mixes_the_two_actors_only_while_the_adversary_is_on() -> None:
    """In the env's units (Pendulum's torque, [-2, 2]): (1 - delta) a_theta + delta F tanh(u), as the reference."""
    actor = agent().actor
    actor.adversary_bound = 0.5
    obs = th.randn(6, 3)
    protagonist = actor.mu(actor.latent_pi(obs)).tanh()
    adversary = actor.adversary.mu(actor.adversary.latent_pi(obs)).tanh()
    assert not th.allclose(protagonist, adversary)
    th.testing.assert_close(actor(obs, deterministic=True), protagonist)
    actor.adversary_active = True
    torque = 2.0 * actor(obs, deterministic=True)  # SB3 unscales [-1, 1] to the env's box
    th.testing.assert_close(torque, 0.9 * (2.0 * protagonist) + 0.1 * 0.5 * adversary)
    actions, log_prob = actor.action_log_prob(obs)
    assert actions.shape == (6, 1) and log_prob.shape == (6,)


def test_the_mix_is_in_the_env_units_of_an_asymmetric_box() -> None:
    """Box [0, 4] (centre 2, half-range 2): env action (1 - delta)(2 + 2 a) + delta F u."""
    env = gym.wrappers.RescaleAction(gym.make("Pendulum-v1"), np.float32(0.0), np.float32(4.0))
    actor = UACERSAC("MlpPolicy", env, seed=0, policy_kwargs=dict(POLICY)).actor
    actor.adversary_active, actor.adversary_bound = True, 0.5
    obs = th.randn(6, 3)
    protagonist = actor.mu(actor.latent_pi(obs)).tanh()
    adversary = actor.adversary.mu(actor.adversary.latent_pi(obs)).tanh()
    executed = 2.0 + 2.0 * actor(obs, deterministic=True)
    th.testing.assert_close(executed, 0.9 * (2.0 + 2.0 * protagonist) + 0.1 * 0.5 * adversary)


def q_toy(obs: th.Tensor, action: th.Tensor) -> th.Tensor:
    """Any differentiable critic of shape (batch,)."""
    return (1.5 * action[:, 0]) ** 2 + obs.sum(dim=1)


def sample(actor, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """By hand: a = tanh(u), u ~ N(mu, sigma) reparametrised; log pi = log N(u) - sum log(1 - a^2 + 1e-6)."""
    mean, log_std, _ = actor.get_action_dist_params(obs)
    gaussian = Normal(mean, log_std.exp())
    u = gaussian.rsample()
    a = th.tanh(u)
    return a, gaussian.log_prob(u).sum(dim=1) - th.log(1 - a**2 + 1e-6).sum(dim=1)


def grads(module: th.nn.Module) -> list[th.Tensor | None]:
    return [None if p.grad is None else p.grad.clone() for p in module.parameters()]


def protagonist_parameters(actor: MixedNEActor) -> list[th.nn.Parameter]:
    return [
        p
        for name, p in actor.named_parameters()
        if not name.startswith("adversary") and "log_adv" not in name
    ]


def test_the_two_actor_losses_and_gradients_equal_hand_computations_on_a_fixed_batch() -> None:
    """theta: alpha log pi_theta - Q(s, a_mix), omega held; omega: alpha_w log pi_omega + Q(s, a_mix), theta held."""
    actor = agent().actor
    actor.adversary_active, actor.adversary_bound = True, 0.5
    obs = th.randn(16, 3, generator=th.Generator().manual_seed(0))

    th.manual_seed(3)
    action, log_prob = actor.action_log_prob(obs)
    (0.2 * log_prob - q_toy(obs, action)).mean().backward()
    got = grads(actor)
    actor.zero_grad()
    th.manual_seed(3)
    a_theta, log_pi_theta = sample(actor, obs)
    a_omega, _ = sample(actor.adversary, obs)
    th.testing.assert_close(action, 0.9 * a_theta + 0.025 * a_omega)
    th.testing.assert_close(log_prob, log_pi_theta)
    (0.2 * log_pi_theta - q_toy(obs, 0.9 * a_theta + 0.025 * a_omega.detach())).mean().backward()
    for mine, hand in zip(got, grads(actor), strict=True):
        assert (mine is None) == (hand is None)
        if hand is not None:
            th.testing.assert_close(mine, hand)
    assert all(p.grad is None for p in actor.adversary.parameters())

    actor.zero_grad()
    th.manual_seed(4)
    loss, _ = actor.adversary_loss(obs, q_toy)
    loss.backward()
    got = grads(actor)
    actor.zero_grad()
    th.manual_seed(4)
    a_theta, _ = sample(actor, obs)  # a fresh sample of both actors
    a_omega, log_pi_omega = sample(actor.adversary, obs)
    hand_loss = (0.005 * log_pi_omega + q_toy(obs, 0.9 * a_theta.detach() + 0.025 * a_omega)).mean()
    hand_loss.backward()
    th.testing.assert_close(loss, hand_loss)
    for mine, hand in zip(got, grads(actor), strict=True):
        assert (mine is None) == (hand is None)
        if hand is not None:
            th.testing.assert_close(mine, hand)
    assert all(p.grad is None for p in protagonist_parameters(actor))


def rmsprop_first_step(param: th.Tensor, grad: th.Tensor, lr: float) -> th.Tensor:
    """SGLD's first step without noise: V = (1 - 0.999) g^2, theta - lr g / (sqrt(V) + 1e-8)."""
    return param - lr * grad / ((0.001 * grad**2).sqrt() + 1e-8)


@pytest.mark.parametrize("algo", [SAC, UACERSAC])
def test_one_actor_step_updates_the_protagonist_then_the_adversary_on_fresh_samples_then_its_temperature(
    algo: type,
) -> None:
    policy = ActorChoicePolicy if algo is SAC else "MlpPolicy"
    kwargs = dict(POLICY, actor_optimizer_kwargs=dict(REFERENCE_SGLD_KWARGS, noise=0.0))
    model = algo(
        policy, ProtagonistView(task), seed=0, learning_starts=20, batch_size=16, policy_kwargs=kwargs
    )
    trainer = AdversarialTrainer(model, None, method="mixedne-ld", n_iterations=1)
    trainer.method.setup(trainer)
    actor = model.actor
    assert actor.adversary_bound == 0.5  # the Pendulum task's force limit
    actor.adversary_active = True
    lr = actor.optimizer.param_groups[0]["lr"]
    obs = th.randn(16, 3, generator=th.Generator().manual_seed(1))
    before = copy.deepcopy(actor)

    th.manual_seed(5)
    action, log_prob = actor.action_log_prob(obs)  # SAC's actor-loss batch
    actor.optimizer.zero_grad()
    (0.2 * log_prob - actor.q_function(obs, action)).mean().backward()
    th.manual_seed(6)
    actor.optimizer.step()

    hand = copy.deepcopy(before)
    hand.q_function = actor.q_function
    th.manual_seed(5)
    a_theta, log_pi_theta = sample(hand, obs)
    a_omega, _ = sample(hand.adversary, obs)
    (0.2 * log_pi_theta - actor.q_function(obs, 0.9 * a_theta + 0.025 * a_omega.detach())).mean().backward()
    with th.no_grad():
        for p, q in zip(protagonist_parameters(hand), protagonist_parameters(actor), strict=True):
            p.copy_(rmsprop_first_step(p, p.grad, lr))
            th.testing.assert_close(q, p)
    hand.zero_grad()
    th.manual_seed(6)
    a_theta, _ = sample(hand, obs)  # after the protagonist's update
    a_omega, log_pi_omega = sample(hand.adversary, obs)
    (0.005 * log_pi_omega + actor.q_function(obs, 0.9 * a_theta.detach() + 0.025 * a_omega)).mean().backward()
    with th.no_grad():
        for p, q in zip(hand.adversary.parameters(), actor.adversary.parameters(), strict=True):
            th.testing.assert_close(q, rmsprop_first_step(p, p.grad, lr))
    # Adam's first step on -(log alpha_w (log pi_omega + target)) moves log alpha_w by lr * sign of its gradient
    gradient = -(log_pi_omega.detach().mean() - 1.0)
    expected = math.log(0.005) - 3e-4 * float(th.sign(gradient))
    assert actor.log_adversary_ent_coef.item() == pytest.approx(expected, abs=1e-7)
    assert actor.batch_observations is None and all(p.grad is None for p in actor.adversary.parameters())


@pytest.mark.parametrize("algo", [SAC, UACERSAC])
def test_both_actors_learn_with_sgld_and_evaluation_sees_the_protagonist_alone(algo: type, tmp_path) -> None:
    model = agent(algo)
    assert isinstance(model.actor.optimizer.inner, PreconditionedSGLD)
    assert isinstance(model.critic.optimizer, th.optim.Adam)
    assert model.actor.optimizer.defaults == {
        **model.actor.optimizer.defaults,
        **REFERENCE_SGLD_KWARGS,
    }  # the reference code's settings (the method's policy_kwargs)
    before = [p.clone() for p in model.actor.adversary.parameters()]
    trainer = AdversarialTrainer(
        model, None, method="mixedne-ld", n_iterations=2, episodes_per_agent=2, seed=0, log_folder=tmp_path
    )

    active = []
    original = model.train
    model.train = lambda *args, **kwargs: (
        active.append(model.actor.adversary_active),
        original(*args, **kwargs),
    )
    trainer.learn()
    assert active and all(active)  # every gradient step saw the mixed action
    assert not model.actor.adversary_active  # evaluation and predict after training: delta = 0
    assert model.num_timesteps == 2 * 2 * HORIZON
    assert any(not th.equal(a, b) for a, b in zip(before, model.actor.adversary.parameters(), strict=True))
    step = model.actor.optimizer.state[next(model.actor.adversary.parameters())]["step"]
    assert step == model._n_updates
    logged = pd.read_csv(tmp_path / "protagonist" / "progress.csv")["train/adversary_ent_coef"]
    assert logged.iloc[-1] == pytest.approx(model.actor.adversary_ent_coef) and logged.iloc[-1] != 0.005
    obs = np.zeros(3, np.float32)
    action, _ = model.predict(obs, deterministic=True)
    with th.no_grad():
        expected = model.actor.mu(model.actor.latent_pi(th.zeros(1, 3))).tanh().numpy()[0] * 2.0
    np.testing.assert_allclose(action, expected, rtol=1e-5, atol=1e-6)


def test_mixedne_ld_sets_delta_and_rejects_plain_agents() -> None:
    model = agent()
    trainer = AdversarialTrainer(
        model, None, method="mixedne-ld", method_kwargs=dict(delta=0.3), n_iterations=1
    )
    trainer.method.setup(trainer)
    assert model.actor.delta == 0.3
    plain = UACERSAC("MlpPolicy", ProtagonistView(task), policy_kwargs=dict(net_arch=[8]))
    with pytest.raises(
        ValueError, match=r"policy_kwargs=MixedNELD.policy_kwargs\('protagonist'\).*got an actor"
    ):
        AdversarialTrainer(plain, None, method="mixedne-ld", n_iterations=1).learn()
    with pytest.raises(
        ValueError, match=r"delta \(the adversary's influence\) must be a number in \[0, 1\], got 1.5"
    ):
        MixedNELD(delta=1.5)
    with pytest.raises(ValueError, match=r"must be a number in \[0, 1\], got 'x'"):
        MixedNELD(delta="x")
    with pytest.raises(ValueError, match=r"must be a number in \[0, 1\], got -0.1"):
        UACERSAC(
            "MlpPolicy",
            ProtagonistView(task),
            policy_kwargs=dict(POLICY, actor_kwargs=dict(delta=-0.1)),
        )
    assert isinstance(agent().actor, MixedNEActor)


def test_the_adversarys_update_needs_the_q_function_and_the_protagonists_batch() -> None:
    model = agent()
    actor = model.actor
    with pytest.raises(
        RuntimeError, match=r"no Q function for the adversary's update; the mixedne-ld method"
    ):
        actor.adversary_update(actor.optimizer)
    trainer = AdversarialTrainer(model, None, method="mixedne-ld", n_iterations=1)
    trainer.method.setup(trainer)
    with pytest.raises(RuntimeError, match=r"no actor-loss batch for the adversary's update; it follows"):
        actor.adversary_update(actor.optimizer)


@pytest.mark.parametrize("target_mix", ["reference", "adversary"])
def test_the_td_targets_next_action_mixes_as_the_reference_does(target_mix: str) -> None:
    """sac_ld.py's _next_q mixes two samples of the protagonist's policy ("reference", the default);
    "adversary" mixes in the adversary's sample. The log-probability is the protagonist's first sample's."""
    model = agent()
    trainer = AdversarialTrainer(
        model, None, method="mixedne-ld", method_kwargs=dict(target_mix=target_mix), n_iterations=1
    )
    trainer.method.setup(trainer)
    actor = model.actor
    actor.adversary_active = True
    obs = th.randn(16, 3, generator=th.Generator().manual_seed(2))
    with th.no_grad():
        th.manual_seed(5)
        action, log_prob = actor.action_log_prob(obs)
        th.manual_seed(5)
        a_1, log_pi_1 = sample(actor, obs)
        second, _ = sample(actor if target_mix == "reference" else actor.adversary, obs)
    share = 0.1 * second if target_mix == "reference" else 0.1 * 0.5 / 2.0 * second  # F = 0.5 of 2
    th.testing.assert_close(action, 0.9 * a_1 + share)
    th.testing.assert_close(log_prob, log_pi_1)
    assert actor.batch_observations is None  # the target's batch is not the actor loss's


def test_target_mix_is_part_of_the_method_state_and_is_checked() -> None:
    assert MixedNELD().target_mix == "reference"
    assert MixedNELD(target_mix="adversary").state_dict()["target_mix"] == "adversary"
    method = MixedNELD()
    method.load_state_dict({"delta": 0.1, "adversary_bound": None})  # a checkpoint from before
    assert method.target_mix == "adversary"  # what it ran
    with pytest.raises(ValueError, match=r"target_mix must be one of 'reference', 'adversary', got 'both'"):
        MixedNELD(target_mix="both")
