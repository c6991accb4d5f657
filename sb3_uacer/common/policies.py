"""SB3's SAC policy with a choosable actor and actor optimiser, the one place methods change the actor.

QARL's adversary (per-sample temperature from the observation) and SAC MixedNE-LD (a protagonist and an
adversary actor, trained with SGLD) differ from SAC only in the actor. Putting that choice in the policy
makes it work the same for SB3's ``SAC`` (with ``ActorChoicePolicy``) and for ``UACERSAC`` (whose policy
derives from it): one mechanism, the algorithms' gradient steps unchanged.
"""

from __future__ import annotations

import itertools
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.sac.policies import Actor, SACPolicy


class ActorChoicePolicy(SACPolicy):
    """``SACPolicy`` whose actor class and actor optimiser are parameters.

    :param actor_class: a subclass of SB3's SAC ``Actor``, built with the policy's actor arguments
        plus ``actor_kwargs``
    :param actor_kwargs: extra keyword arguments of ``actor_class``
    :param actor_optimizer_class: the actor's optimiser; ``None``: ``optimizer_class`` (as in SB3)
    :param actor_optimizer_kwargs: its keyword arguments (``optimizer_kwargs`` are for the critics then)
    Other parameters are those of SB3's ``SACPolicy``.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        *args: Any,
        actor_class: type[Actor] = Actor,
        actor_kwargs: dict[str, Any] | None = None,
        actor_optimizer_class: type[th.optim.Optimizer] | None = None,
        actor_optimizer_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        if not (isinstance(actor_class, type) and issubclass(actor_class, Actor)):
            raise ValueError(f"actor_class must be a subclass of SB3's SAC Actor, got {actor_class!r}")
        # Plain attributes may be set before nn.Module.__init__; _build (called from the parent
        # constructor) needs them.
        self.actor_class = actor_class
        self.actor_extra_kwargs = dict(actor_kwargs or {})
        self.actor_optimizer_class = actor_optimizer_class
        self.actor_optimizer_kwargs = dict(actor_optimizer_kwargs or {})
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        if self.actor_optimizer_class is not None:
            self.actor.optimizer = self.actor_optimizer_class(
                self.actor.parameters(),
                lr=lr_schedule(1),  # type: ignore[call-arg]
                **self.actor_optimizer_kwargs,
            )

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> Actor:
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return self.actor_class(**actor_kwargs, **self.actor_extra_kwargs).to(self.device)

    def set_training_mode(self, mode: bool) -> None:
        """SB3's, skipped when every module of the actor and the critic is in ``mode`` already.

        SB3 calls it in every gradient step, rollout step and ``predict``: four times per env step of
        an adversarial phase (the learner's three, the frozen opponent's ``predict``), of which two
        change the mode. ``train(mode)`` sets each module's flag through ``nn.Module.__setattr__``:
        ~60 us for UACERSAC's policy, ~160 us for SAC's; reading the flags costs a third of that
        (2-core AMD EPYC, 2026-12-18: ``benchmarks/rollout_cost.md``).
        """
        if self.training != mode or any(
            module.training != mode for module in itertools.chain(self.actor.modules(), self.critic.modules())
        ):
            super().set_training_mode(mode)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            actor_class=self.actor_class,
            actor_kwargs=self.actor_extra_kwargs,
            actor_optimizer_class=self.actor_optimizer_class,
            actor_optimizer_kwargs=self.actor_optimizer_kwargs,
        )
        return data
