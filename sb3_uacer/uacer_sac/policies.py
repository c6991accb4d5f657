"""UACERSAC policies: SB3's SAC actor with a vectorized, diversified ensemble of K critics."""

from __future__ import annotations

import math
import warnings
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    CombinedExtractor,
    FlattenExtractor,
    NatureCNN,
    get_actor_critic_arch,
)
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.sac.policies import Actor
from torch import nn

from sb3_uacer.common.checks import check_bool, check_count, is_integer, is_number
from sb3_uacer.common.policies import ActorChoicePolicy
from sb3_uacer.common.torch_layers import (
    EnsembleMLP,
    MixedPrecisionSequential,
    check_activations,
    draw_activations,
)

DEFAULT_NET_ARCH = [256, 256, 256]
"""The paper's actor and critic architecture: 3 hidden layers of 256 units."""


def _split_net_arch(net_arch: list[int] | dict[str, list[int]]) -> tuple[list[int], list[int]]:
    """SB3's ``get_actor_critic_arch`` (one list for both, or ``{"pi": [...], "qf": [...]}``),
    refusing a hidden-layer size that is not an integer >= 1."""
    actor_arch, critic_arch = get_actor_critic_arch(net_arch)
    if isinstance(net_arch, list):
        named = {"net_arch": actor_arch}
    else:
        named = {"net_arch['pi']": actor_arch, "net_arch['qf']": critic_arch}
    for name, arch in named.items():
        for index, size in enumerate(arch):
            check_count(f"{name}[{index}]", size)
    return actor_arch, critic_arch


class EnsembleCritic(BaseModel):
    """K soft-Q critics ``Q_k(s, a)`` as one vectorized module (see ``EnsembleMLP``).

    Unlike SB3's ``ContinuousCritic``, which returns a tuple of ``(batch, 1)`` tensors, the
    forward pass returns one ``(K, batch)`` tensor, the input of an ensemble aggregation (so at
    K = 2 ``q1, q2 = critic(obs, actions)`` unpacks two ``(batch,)`` rows). ``q1_forward`` is
    SB3's: the first critic's values, ``(batch, 1)``. The K members are heads on one features
    extractor, evaluated once per forward pass (SB3's ``ContinuousCritic`` gives each of its
    critics the same features too).

    ``q_networks`` is one ``EnsembleMLP`` holding all K members as stacked weights, not SAC's list
    of K ``nn.Sequential``: it has no ``len`` and no indexing. Member k's values are row k of the
    forward pass, ``critic(obs, actions)[k]`` (``(batch,)``); its weights are the slices
    ``q_networks.weights[l][k]``, ``q_networks.biases[l][k]``, ``q_networks.out_weight[k]`` and
    ``q_networks.out_bias[k]``.

    :param n_critics: K, at least 2 (the ensemble std needs two members)
    :param activations: per critic, one activation name per hidden layer; ``None``: ``activation_fn``
    :param diverse_init: per-critic Gaussian initialisation (``EnsembleMLP.reset_parameters``)
    :param init_noise: spread of the per-critic initialisation scale
    """

    features_extractor: BaseFeaturesExtractor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 5,
        share_features_extractor: bool = False,
        activations: list[list[str]] | None = None,
        diverse_init: bool = False,
        init_noise: float = 0.1,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        self.share_features_extractor = share_features_extractor
        self.n_critics = n_critics
        self.q_networks = EnsembleMLP(
            n_critics,
            features_dim + get_action_dim(action_space),
            net_arch,
            activations=activations,
            activation_fn=activation_fn,
            diverse_init=diverse_init,
            init_noise=init_noise,
        )

    def forward(self, obs: PyTorchObs, actions: th.Tensor, detach_weights: bool = False) -> th.Tensor:
        """All K values ``Q_k(obs, actions)``, shape ``(K, batch)``.

        :param detach_weights: no gradient to the critic weights, its features extractor's
            included (the actor loss needs only d Q / d actions)
        """
        # The critic's gradient must not reach a features extractor it shares with the actor.
        with th.set_grad_enabled(
            th.is_grad_enabled() and not (self.share_features_extractor or detach_weights)
        ):
            features = self.extract_features(obs, self.features_extractor)
        return self.q_networks(th.cat([features, actions], dim=1), detach_weights=detach_weights)

    def q1_forward(self, obs: PyTorchObs, actions: th.Tensor) -> th.Tensor:
        """The first critic's values, shape ``(batch, 1)``, as SB3's ``ContinuousCritic.q1_forward``
        (all K are computed: the members share each batched matmul)."""
        return self(obs, actions)[0].unsqueeze(-1)


class UACERPolicy(ActorChoicePolicy):
    """SAC's policy (actor, critic, target critic) with an ``EnsembleCritic`` of K critics.

    Defaults follow the paper: K = 5, 3 x 256 hidden layers for actor and critics, and diverse
    critics. The per-critic activations are drawn once (from torch's seeded RNG) so that critic
    and target critic share them; they are reported in the constructor parameters, which is how
    a saved model gets the same ones back.

    :param n_critics: K, the ensemble size (>= 2)
    :param diversity: per-critic activations drawn from {ReLU, LeakyReLU, ELU} and per-critic
        Gaussian initialisation; ``False``: the same initialisation scheme and ``activation_fn``
        (ReLU) for all critics
    :param critic_activations: the per-critic activation names (K lists of one name per hidden
        layer); ``None`` draws them when ``diversity`` is on
    :param init_noise: spread of the per-critic initialisation scale when ``diversity`` is on
    :param optimizer_kwargs: default ``{"fused": True}`` with ``th.optim.Adam`` (one kernel per
        optimizer step; on CPU since torch 2.4), where SB3's policies use ``{}``; pass ``{}`` for SB3's

    Other parameters are those of ``ActorChoicePolicy`` (the actor's class and optimiser) and SB3's
    ``SACPolicy``.
    """

    critic: EnsembleCritic  # type: ignore[assignment]  # SB3 types it ContinuousCritic, which EnsembleCritic is not
    critic_target: EnsembleCritic  # type: ignore[assignment]  # SB3 types it ContinuousCritic, which EnsembleCritic is not

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        use_sde: bool = False,
        log_std_init: float = -3,
        use_expln: bool = False,
        clip_mean: float = 2.0,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        n_critics: int = 5,
        share_features_extractor: bool = False,
        diversity: bool = True,
        critic_activations: list[list[str]] | None = None,
        init_noise: float = 0.1,
        actor_class: type[Actor] = Actor,
        actor_kwargs: dict[str, Any] | None = None,
        actor_optimizer_class: type[th.optim.Optimizer] | None = None,
        actor_optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if not is_integer(n_critics) or n_critics < 2:
            raise ValueError(
                f"n_critics must be an integer >= 2 (the ensemble std needs two critics), got {n_critics!r}"
            )
        n_critics = int(n_critics)
        diversity = check_bool("diversity", diversity)
        if not (is_number(init_noise) and 0 <= init_noise < math.inf):
            raise ValueError(f"init_noise must be a finite number >= 0, got {init_noise!r}")
        if not (isinstance(activation_fn, type) and issubclass(activation_fn, nn.Module)):
            raise ValueError(
                "activation_fn must be a torch.nn.Module class such as th.nn.ReLU (not an instance), "
                f"got {activation_fn!r}"
            )
        if net_arch is None:
            net_arch = list(DEFAULT_NET_ARCH)
        _, critic_arch = _split_net_arch(net_arch)
        if diversity and critic_activations is None:
            if activation_fn is not nn.ReLU:
                warnings.warn(
                    f"activation_fn={activation_fn.__name__} applies to the actor only: diverse critics draw "
                    "their activations from relu, leaky_relu and elu (diversity=False gives them activation_fn)",
                    stacklevel=2,
                )
            critic_activations = draw_activations(n_critics, len(critic_arch))
        if critic_activations is not None:
            check_activations(critic_activations, n_critics, len(critic_arch), name="critic activations")
        if optimizer_kwargs is None:
            optimizer_kwargs = {"fused": True} if optimizer_class is th.optim.Adam else {}
        # Plain attributes may be set before nn.Module.__init__; make_critic (called from the
        # parent constructor) needs them.
        self.diversity: bool = diversity
        self._critic_activations: list[list[str]] | None = critic_activations
        self.init_noise: float = float(init_noise)
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch=net_arch,
            activation_fn=activation_fn,
            use_sde=use_sde,
            log_std_init=log_std_init,
            use_expln=use_expln,
            clip_mean=clip_mean,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            normalize_images=normalize_images,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            n_critics=n_critics,
            share_features_extractor=share_features_extractor,
            actor_class=actor_class,
            actor_kwargs=actor_kwargs,
            actor_optimizer_class=actor_optimizer_class,
            actor_optimizer_kwargs=actor_optimizer_kwargs,
        )

    def make_critic(  # type: ignore[override]  # SB3's SACPolicy returns a ContinuousCritic
        self, features_extractor: BaseFeaturesExtractor | None = None
    ) -> EnsembleCritic:
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        critic_kwargs.update(
            activations=self._critic_activations, diverse_init=self.diversity, init_noise=self.init_noise
        )
        return EnsembleCritic(**critic_kwargs).to(self.device)

    @property
    def critic_activations(self) -> list[list[str]] | None:
        """The critics' activations: those drawn or given at construction, or those of the weights
        loaded since (``load_state_dict`` takes them from the saved critics)."""
        return self.critic.q_networks.activations

    def set_compute_dtype(self, dtype: th.dtype | None) -> None:
        """Compute the hidden layers of the critics and of every actor in ``dtype`` (mixed precision).

        The weights, their gradients and the optimiser states stay in the weights' dtype; the
        critics' outputs, the actors' mean and log-std layers and all that follows do too.
        ``None``: everything in the weights' dtype.
        """
        for critic in (self.critic, self.critic_target):
            critic.q_networks.compute_dtype = dtype
        for module in list(self.actor.modules()):  # MixedNE-LD's actor holds a second one
            if not isinstance(module, Actor):
                continue
            if not isinstance(module.latent_pi, MixedPrecisionSequential):
                module.latent_pi = MixedPrecisionSequential(*module.latent_pi)
            module.latent_pi.compute_dtype = dtype

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            share_features_extractor=self.share_features_extractor,
            diversity=self.diversity,
            critic_activations=self.critic_activations,
            init_noise=self.init_noise,
        )
        return data


MlpPolicy = UACERPolicy


class CnnPolicy(UACERPolicy):
    """``UACERPolicy`` for image observations (SB3's ``NatureCNN``, as SB3's SAC ``CnnPolicy``)."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        features_extractor_class: type[BaseFeaturesExtractor] = NatureCNN,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            features_extractor_class=features_extractor_class,
            **kwargs,
        )


class MultiInputPolicy(UACERPolicy):
    """``UACERPolicy`` for dict observations (SB3's ``CombinedExtractor``: ``NatureCNN`` for image keys)."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            features_extractor_class=features_extractor_class,
            **kwargs,
        )
