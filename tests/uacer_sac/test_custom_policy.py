"""SB3's SAC policy and algorithm arguments work the same in UACERSAC (after SB3's tests/test_custom_policy.py)."""

import itertools
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC, HerReplayBuffer
from stable_baselines3.common.buffers import NStepReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import BitFlippingEnv
from stable_baselines3.common.logger import configure
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize
from torch import nn

from sb3_uacer import UACERSAC

SMALL = dict(learning_starts=10, batch_size=8, buffer_size=200, seed=0)


def actor_signature(model: SAC) -> tuple[str, dict[str, tuple[int, ...]]]:
    """What the actor is made of: its modules and its parameter shapes."""
    return str(model.actor), {name: tuple(p.shape) for name, p in model.actor.state_dict().items()}


@pytest.mark.parametrize(
    ("policy_kwargs", "algo_kwargs"),
    [
        (dict(net_arch=[]), {}),
        (dict(net_arch=[4]), {}),
        (dict(net_arch=dict(pi=[8, 4], qf=[6])), {}),
        (dict(net_arch=dict(pi=[], qf=[6, 6])), {}),
        (dict(net_arch=[4], activation_fn=nn.Tanh, diversity=False), {}),
        (dict(net_arch=[4], log_std_init=-1.0), {}),
        (dict(net_arch=[4], use_expln=True, log_std_init=-1.0, clip_mean=1.0), dict(use_sde=True)),
        (dict(net_arch=[4], clip_mean=0.0), dict(use_sde=True)),
    ],
)
def test_policy_kwargs_build_sb3_sacs_actor(tmp_path: Path, policy_kwargs: dict, algo_kwargs: dict) -> None:
    sac_kwargs = {k: v for k, v in policy_kwargs.items() if k != "diversity"}
    sac = SAC("MlpPolicy", "Pendulum-v1", policy_kwargs=sac_kwargs, **algo_kwargs, **SMALL)
    model = UACERSAC("MlpPolicy", "Pendulum-v1", policy_kwargs=policy_kwargs, **algo_kwargs, **SMALL)
    assert actor_signature(model) == actor_signature(sac)
    net_arch = policy_kwargs["net_arch"]
    critic_arch = net_arch["qf"] if isinstance(net_arch, dict) else net_arch
    dims = [3 + 1, *critic_arch]
    assert [tuple(w.shape) for w in model.critic.q_networks.weights] == [
        (5, a, b) for a, b in itertools.pairwise(dims)
    ]
    if policy_kwargs.get("diversity", True):
        assert [len(row) for row in model.policy.critic_activations] == [len(critic_arch)] * 5

    model.learn(30)
    obs = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, -2.0]], dtype=np.float32)
    action, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "model")
    loaded = UACERSAC.load(tmp_path / "model")
    assert actor_signature(loaded) == actor_signature(model)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], action)


def test_no_hidden_layer_makes_k_linear_critics() -> None:
    """``net_arch=[]``: Q_k(s, a) = w_k . [s, a] + b_k, K distinct linear members (diversity = initialisation)."""
    model = UACERSAC("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[]), **SMALL)
    heads = model.critic.q_networks
    assert model.policy.critic_activations == [[]] * 5
    obs, actions = th.randn(4, 3), th.rand(4, 1)
    inputs = th.cat([obs, actions], dim=1)
    expected = th.stack([inputs @ heads.out_weight[k, 0] + heads.out_bias[k] for k in range(5)])
    th.testing.assert_close(model.critic(obs, actions), expected)
    scales = heads.out_weight.detach().flatten(1).norm(dim=1)
    assert len(set(scales.round(decimals=5).tolist())) == 5


def test_net_arch_dict_needs_both_keys_like_sac() -> None:
    with pytest.raises(AssertionError, match="no key 'qf' was provided"):
        UACERSAC("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=dict(pi=[8])))


def test_activation_fn_reaches_critics_without_diversity_and_warns_with_it() -> None:
    model = UACERSAC(
        "MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[4], activation_fn=nn.Tanh, diversity=False)
    )
    heads = model.critic.q_networks
    obs, actions = th.randn(3, 3), th.rand(3, 1)
    hidden = th.tanh(th.cat([obs, actions], dim=1) @ heads.weights[0][1] + heads.biases[0][1])
    th.testing.assert_close(
        model.critic(obs, actions)[1], hidden @ heads.out_weight[1, 0] + heads.out_bias[1]
    )
    with pytest.warns(UserWarning, match="activation_fn=Tanh applies to the actor only"):
        diverse = UACERSAC(
            "MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[4], activation_fn=nn.Tanh)
        )
    assert {name for row in diverse.policy.critic_activations for name in row} <= {
        "relu",
        "leaky_relu",
        "elu",
    }


@pytest.mark.parametrize(
    ("optimizer_class", "optimizer_kwargs"),
    [(th.optim.AdamW, dict(weight_decay=0.0)), (th.optim.RMSprop, dict(alpha=0.9)), (th.optim.AdamW, None)],
)
def test_custom_optimizer_like_sac(
    optimizer_class: type[th.optim.Optimizer], optimizer_kwargs: dict | None
) -> None:
    policy_kwargs = dict(optimizer_class=optimizer_class, optimizer_kwargs=optimizer_kwargs, net_arch=[8])
    sac = SAC("MlpPolicy", "Pendulum-v1", policy_kwargs=policy_kwargs, **SMALL)
    model = UACERSAC("MlpPolicy", "Pendulum-v1", policy_kwargs=policy_kwargs, **SMALL).learn(30)
    for ours, theirs in [
        (model.actor.optimizer, sac.actor.optimizer),
        (model.critic.optimizer, sac.critic.optimizer),
    ]:
        assert type(ours) is optimizer_class
        assert ours.defaults == theirs.defaults
    assert type(model.ent_coef_optimizer) is type(sac.ent_coef_optimizer)


def test_default_adam_is_fused() -> None:
    """The one intended optimiser difference: the actor's and critics' default Adam is the fused one."""
    model = UACERSAC("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[8]))
    assert model.actor.optimizer.defaults["fused"] and model.critic.optimizer.defaults["fused"]


@pytest.mark.parametrize("actor_learning_starts", [0, 10_000])  # the actor learns / only the critics do
def test_use_sde_resamples_the_exploration_matrix_each_gradient_step(actor_learning_starts: int) -> None:
    model = UACERSAC(
        "MlpPolicy",
        "Pendulum-v1",
        use_sde=True,
        actor_learning_starts=actor_learning_starts,
        policy_kwargs=dict(net_arch=[8]),
        **SMALL,
    )
    model.learn(20)
    before = model.actor.action_dist.exploration_mat.clone()
    used = []  # the exploration matrix each action_log_prob call samples with
    action_log_prob = model.actor.action_log_prob

    def recording_action_log_prob(obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        used.append(model.actor.action_dist.exploration_mat.clone())
        return action_log_prob(obs)

    model.actor.action_log_prob = recording_action_log_prob
    gradient_steps = 3
    model.train(gradient_steps=gradient_steps, batch_size=8)
    assert len(used) == 2 * gradient_steps  # the actor loss's and the target's actions, each step
    per_step = used[::2]
    for step in range(gradient_steps):  # one matrix per step, for its actor loss and its target alike
        assert th.equal(used[2 * step + 1], per_step[step])
    # a fresh matrix in every step: unlike the one from learn() and unlike every other step's
    assert all(not th.equal(a, b) for a, b in itertools.combinations([before, *per_step], 2))


def test_n_envs_collect_and_update_like_sac() -> None:
    kwargs = dict(train_freq=2, gradient_steps=-1, policy_kwargs=dict(net_arch=[8]), **SMALL)
    sac = SAC("MlpPolicy", make_vec_env("Pendulum-v1", n_envs=3), **kwargs).learn(60)
    model = UACERSAC("MlpPolicy", make_vec_env("Pendulum-v1", n_envs=3), **kwargs).learn(60)
    assert model.num_timesteps == sac.num_timesteps == 60
    assert model._n_updates == sac._n_updates > 0
    assert model.replay_buffer.size() == sac.replay_buffer.size()


def test_her_replay_buffer(tmp_path: Path) -> None:
    env = BitFlippingEnv(n_bits=4, continuous=True, max_steps=4)
    model = UACERSAC(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=2, goal_selection_strategy="future"),
        policy_kwargs=dict(net_arch=[8]),
        **SMALL,
    ).learn(40)
    assert isinstance(model.replay_buffer, HerReplayBuffer) and model._n_updates > 0
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "her")
    loaded = UACERSAC.load(tmp_path / "her", env=env)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], action)


def test_vec_normalize_normalizes_the_sampled_batches() -> None:
    env = VecNormalize(make_vec_env("Pendulum-v1", n_envs=1))
    model = UACERSAC("MlpPolicy", env, policy_kwargs=dict(net_arch=[8]), **SMALL).learn(20)
    seen = []
    sample = model.replay_buffer.sample
    model.replay_buffer.sample = lambda batch_size, env=None: seen.append(env) or sample(batch_size, env=env)
    model.train(gradient_steps=2, batch_size=8)
    assert seen == [env, env]


def test_n_step_returns_bootstrap_with_the_buffers_discounts() -> None:
    """``n_steps > 1``: SB3's n-step buffer gives each sample its own discount, which the target uses."""
    model = UACERSAC(
        "MlpPolicy",
        "Pendulum-v1",
        n_steps=3,
        aggregation="mean",
        ent_coef=0.1,
        learning_rate=0.0,
        policy_kwargs=dict(net_arch=[4], n_critics=2),
        **SMALL,
    )
    assert isinstance(model.replay_buffer, NStepReplayBuffer) and model.replay_buffer.n_steps == 3
    model.set_logger(configure(None, []))
    with th.no_grad():
        for p in model.critic.parameters():
            p.zero_()
        model.critic.q_networks.out_bias.copy_(th.tensor([[1.0], [3.0]]))
    model.critic_target.load_state_dict(model.critic.state_dict())
    rewards, dones = th.tensor([[1.0], [0.0], [2.0], [1.0]]), th.tensor([[0.0], [0.0], [0.0], [1.0]])
    discounts = th.tensor([[0.5], [0.25], [0.9], [0.8]])
    batch = ReplayBufferSamples(th.zeros(4, 3), th.zeros(4, 1), th.zeros(4, 3), dones, rewards, discounts)
    model.replay_buffer.sample = lambda batch_size, env=None: batch
    model.actor.action_log_prob = lambda obs: (
        th.zeros(obs.shape[0], 1, requires_grad=True),
        th.full((obs.shape[0],), -1.0),
    )
    model.train(gradient_steps=1, batch_size=4)
    model._record_train_stats()

    target = rewards.flatten() + (1 - dones.flatten()) * discounts.flatten() * (2.0 + 0.1)
    expected = 0.5 * sum(((q - target) ** 2).mean() for q in (1.0, 3.0))
    assert model.logger.name_to_value["train/critic_loss"] == pytest.approx(expected.item(), rel=1e-5)
