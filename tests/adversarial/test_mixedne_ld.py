"""SAC MixedNE-LD: the mixed action, the adversary's reversed gradient, SGLD actors, delta = 0 outside training."""

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC

from sb3_uacer import UACERSAC, AdversarialTrainer
from sb3_uacer.adversarial import MixedNEActor, MixedNELD, PreconditionedSGLD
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
    actor = agent().actor
    obs = th.randn(6, 3)
    protagonist = actor.mu(actor.latent_pi(obs)).tanh()
    adversary = actor.adversary.mu(actor.adversary.latent_pi(obs)).tanh()
    assert not th.allclose(protagonist, adversary)
    th.testing.assert_close(actor(obs, deterministic=True), protagonist)
    actor.adversary_active = True
    th.testing.assert_close(actor(obs, deterministic=True), 0.9 * protagonist + 0.1 * adversary)
    actions, log_prob = actor.action_log_prob(obs)
    assert actions.shape == (6, 1) and log_prob.shape == (6,)


def test_one_loss_gives_the_adversary_the_gradient_of_minimising_q() -> None:
    """SAC's actor loss through the mixed action equals separate losses: theta maximises Q, omega minimises it."""
    actor = agent().actor
    actor.adversary_active = True
    obs = th.randn(16, 3)
    weights = th.tensor([[1.5]])

    def q_value(action: th.Tensor) -> th.Tensor:
        return (action @ weights).squeeze(1) ** 2  # any differentiable critic

    th.manual_seed(3)
    action, log_prob = actor.action_log_prob(obs)
    (0.2 * log_prob - q_value(action)).mean().backward()
    reversed_grads = [p.grad.clone() for p in actor.adversary.parameters()]
    protagonist_grads = [p.grad.clone() for p in actor.mu.parameters()]

    actor.zero_grad()
    th.manual_seed(3)
    mean, log_std, _ = actor.get_action_dist_params(obs)
    own, own_log_prob = actor.action_dist.log_prob_from_params(mean, log_std)
    other = actor.adversary(obs)
    (0.2 * own_log_prob - q_value(0.9 * own + 0.1 * other.detach())).mean().backward()  # protagonist
    q_value(0.9 * own.detach() + 0.1 * other).mean().backward()  # adversary: descend Q
    for got, expected in zip(reversed_grads, [p.grad for p in actor.adversary.parameters()], strict=True):
        th.testing.assert_close(got, expected)
    for got, expected in zip(protagonist_grads, [p.grad for p in actor.mu.parameters()], strict=True):
        th.testing.assert_close(got, expected)


@pytest.mark.parametrize("algo", [SAC, UACERSAC])
def test_both_actors_learn_with_sgld_and_evaluation_sees_the_protagonist_alone(algo: type) -> None:
    model = agent(algo)
    assert isinstance(model.actor.optimizer, PreconditionedSGLD)
    assert isinstance(model.critic.optimizer, th.optim.Adam)
    assert model.actor.optimizer.defaults["noise"] == 1e-3 and model.actor.optimizer.defaults["beta"] == 0.999
    before = [p.clone() for p in model.actor.adversary.parameters()]
    trainer = AdversarialTrainer(
        model, None, method="mixedne-ld", n_iterations=2, episodes_per_agent=2, seed=0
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
    obs = np.zeros(3, np.float32)
    action, _ = model.predict(obs, deterministic=True)
    with th.no_grad():
        expected = model.actor.mu(model.actor.latent_pi(th.zeros(1, 3))).tanh().numpy()[0] * 2.0
    np.testing.assert_allclose(action, expected, rtol=1e-5)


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
        ValueError, match=r"delta \(the adversary's influence\) must lie in \[0, 1\], got 1.5"
    ):
        MixedNELD(delta=1.5)
    with pytest.raises(ValueError, match=r"must lie in \[0, 1\], got -0.1"):
        UACERSAC(
            "MlpPolicy",
            ProtagonistView(task),
            policy_kwargs=dict(POLICY, actor_kwargs=dict(delta=-0.1)),
        )
    assert isinstance(agent().actor, MixedNEActor)
