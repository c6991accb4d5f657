"""Image observations as in SB3's tests/test_cnn.py: NatureCNN extractors under K ensemble heads."""

from copy import deepcopy
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.envs import FakeImageEnv
from stable_baselines3.common.torch_layers import NatureCNN
from stable_baselines3.common.vec_env import VecTransposeImage, is_vecenv_wrapped

from sb3_uacer import UACERSAC

SIDE = 36
"""The smallest square image NatureCNN's three convolutions accept."""

TINY_CNN = dict(features_extractor_kwargs=dict(features_dim=16), net_arch=[8], n_critics=3)


def image_env() -> FakeImageEnv:
    return FakeImageEnv(screen_height=SIDE, screen_width=SIDE, n_channels=1, discrete=False)


def make_model(env: gym.Env | None = None, policy: str = "CnnPolicy", **policy_kwargs) -> UACERSAC:
    return UACERSAC(
        policy,
        env or image_env(),
        buffer_size=100,
        learning_starts=20,
        batch_size=8,
        seed=0,
        policy_kwargs={**TINY_CNN, **policy_kwargs},
    )


def params_should_match(params, other_params) -> None:
    for param, other in zip(params, other_params, strict=True):
        assert th.equal(param, other)


def params_should_differ(params, other_params) -> None:
    for param, other in zip(params, other_params, strict=True):
        assert not th.allclose(param, other)


@pytest.mark.parametrize("share_features_extractor", [False, True])
def test_cnn_trains_saves_and_loads(tmp_path: Path, share_features_extractor: bool) -> None:
    env = image_env()
    model = make_model(env, share_features_extractor=share_features_extractor).learn(40)
    assert is_vecenv_wrapped(model.get_env(), VecTransposeImage)  # FakeImageEnv is channel last
    assert model._n_updates > 0

    obs, _ = env.reset(seed=1)
    for _ in range(3):
        model.predict(obs, deterministic=False)
    action, _ = model.predict(obs, deterministic=True)
    obs_tensor, _ = model.policy.obs_to_tensor(obs)
    action_tensor = th.as_tensor(action).view(1, -1)
    values = model.critic(obs_tensor, action_tensor)
    target_values = model.critic_target(obs_tensor, action_tensor)
    assert values.shape == (3, 1)

    model.save(tmp_path / "cnn_model")
    loaded = UACERSAC.load(tmp_path / "cnn_model")
    assert loaded.policy.share_features_extractor is share_features_extractor
    assert loaded.policy.critic_activations == model.policy.critic_activations
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], action)
    th.testing.assert_close(loaded.critic(obs_tensor, action_tensor), values)
    th.testing.assert_close(loaded.critic_target(obs_tensor, action_tensor), target_values)


def test_one_critic_extractor_feeds_all_k_heads() -> None:
    model = make_model(n_critics=4)
    critic = model.critic
    assert isinstance(critic.features_extractor, NatureCNN)
    assert isinstance(model.actor.features_extractor, NatureCNN)
    # The K heads are the ensemble, on the extractor's 16 features plus the action's 5 components.
    assert [tuple(w.shape) for w in critic.q_networks.weights] == [(4, 16 + 5, 8)]
    assert len(model.policy.critic_activations) == 4
    assert critic.q_networks.diverse_init

    calls = []
    critic.features_extractor.register_forward_hook(lambda module, inputs, output: calls.append(output.shape))
    obs = th.randint(0, 256, (6, 1, SIDE, SIDE), dtype=th.uint8).float()
    values = critic(obs, th.zeros(6, 5))
    assert values.shape == (4, 6)
    assert calls == [(6, 16)]  # one pass of the extractor for all four heads


@pytest.mark.parametrize("share_features_extractor", [False, True])
def test_features_extractor_target_net(share_features_extractor: bool) -> None:
    """The target critic's extractor is its own copy, Polyak-averaged like the heads (as in SB3's SAC)."""
    model = make_model(share_features_extractor=share_features_extractor)
    policy = model.policy
    assert policy.critic_target.features_extractor is not policy.critic.features_extractor
    assert policy.critic_target.features_extractor is not policy.actor.features_extractor
    shared = policy.actor.features_extractor is policy.critic.features_extractor
    assert shared is share_features_extractor
    optimized = {id(p) for group in model.critic.optimizer.param_groups for p in group["params"]}
    extractor = {id(p) for p in policy.critic.features_extractor.parameters()}
    # The critic loss never trains an extractor it shares with the actor.
    assert extractor.isdisjoint(optimized) is share_features_extractor
    params_should_match(model.critic.parameters(), model.critic_target.parameters())

    model.learn(10)  # below learning_starts: no gradient step yet
    original = deepcopy(list(model.critic.parameters()))
    original_target = deepcopy(list(model.critic_target.parameters()))
    model.tau = 0.0
    model.train(gradient_steps=1, batch_size=8)
    params_should_match(original_target, model.critic_target.parameters())
    params_should_differ(original, model.critic.parameters())

    original = deepcopy(list(model.critic.parameters()))
    model.lr_schedule = model.qf_lr_schedule = model.ent_coef_lr_schedule = lambda _: 0.0
    model.tau = 0.01
    model.train(gradient_steps=1, batch_size=8)
    params_should_differ(original_target, model.critic_target.parameters())
    params_should_match(original, model.critic.parameters())


@pytest.mark.parametrize("normalize_images", [True, False])
def test_normalize_images_reaches_actor_critic_and_target(normalize_images: bool) -> None:
    model = make_model(normalize_images=normalize_images)
    seen: dict[str, float] = {}
    for name in ("actor", "critic", "critic_target"):
        module = getattr(model.policy, name).features_extractor
        module.register_forward_hook(
            lambda _m, inputs, _o, name=name: seen.update({name: inputs[0].max().item()})
        )
    obs = th.full((2, 1, SIDE, SIDE), 255.0)
    model.actor(obs)
    model.critic(obs, th.zeros(2, 5))
    model.critic_target(obs, th.zeros(2, 5))
    assert seen == dict.fromkeys(seen, 1.0 if normalize_images else 255.0) and len(seen) == 3


class PixelsAndState(gym.ObservationWrapper):
    """A dict of an image and a vector, as pixel-based control with proprioception."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        state = gym.spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
        self.observation_space = gym.spaces.Dict({"pixels": env.observation_space, "state": state})

    def observation(self, observation: np.ndarray) -> dict:
        return {"pixels": observation, "state": np.full(3, 0.5, dtype=np.float32)}


def test_images_inside_multi_input_policy(tmp_path: Path) -> None:
    env = PixelsAndState(image_env())
    model = make_model(env, "MultiInputPolicy", features_extractor_kwargs=dict(cnn_output_dim=16))
    assert isinstance(model.critic.features_extractor.extractors["pixels"], NatureCNN)
    assert [tuple(w.shape) for w in model.critic.q_networks.weights] == [(3, 16 + 3 + 5, 8)]
    model.learn(40)
    obs, _ = env.reset(seed=2)
    action, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "dict_model")
    loaded = UACERSAC.load(tmp_path / "dict_model")
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], action)


def test_actor_loss_pass_reaches_the_actions_only() -> None:
    """``detach_weights`` (the actor loss) computes no gradient for the critic's extractor or heads."""
    model = make_model()
    obs = th.randint(0, 256, (4, 1, SIDE, SIDE), dtype=th.uint8).float()
    actions = th.zeros(4, 5, requires_grad=True)
    model.critic(obs, actions, detach_weights=True).sum().backward()
    assert actions.grad is not None and actions.grad.abs().sum() > 0
    assert all(p.grad is None for p in model.critic.parameters())
