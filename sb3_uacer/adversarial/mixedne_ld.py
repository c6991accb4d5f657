"""SAC MixedNE-LD (Kamalaruban et al., NeurIPS 2020): an action adversary inside the agent, Langevin-trained.

One agent holds a protagonist actor pi_theta and an adversary actor pi_omega that share the critic(s).
The executed and stored action is ``(1 - delta) a_theta + delta a_omega`` (delta 0.1); the critics
learn its value as usual, the protagonist maximises it and the adversary minimises it. Both actors
are optimised with preconditioned SGLD (``PreconditionedSGLD``: RMSProp 0.999, eps 1e-8, thermal
noise 1e-3 (1 - 5e-5)^t), the critics with Adam. At evaluation delta = 0: the protagonist acts alone.

All of it lives in the actor (``MixedNEActor``), so SB3's ``SAC`` and ``UACERSAC`` (K critics, TDU
target) run it through their own, unchanged gradient steps: the actor returns the mixed action, and
the adversary's half of it passes a gradient reversal, so SAC's one actor loss ``alpha log pi_theta -
Q(s, a_mix)`` descends Q for omega while it ascends Q for theta.
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any

import torch as th
from stable_baselines3.common.type_aliases import PyTorchObs
from stable_baselines3.sac.policies import Actor

from sb3_uacer.adversarial.methods import METHODS, AdversarialMethod, AgentName, Phase
from sb3_uacer.adversarial.sgld import PreconditionedSGLD

if TYPE_CHECKING:
    from sb3_uacer.adversarial.trainer import AdversarialTrainer

SGLD_KWARGS: dict[str, float] = {"beta": 0.999, "eps": 1e-8, "noise": 1e-3, "noise_decay": 5e-5}
"""The paper's SGLD settings for both actors (the learning rate is the agent's actor learning rate)."""


def _reverse_gradient(tensor: th.Tensor) -> th.Tensor:
    """``tensor`` in the forward pass, ``-grad`` in the backward pass."""
    return 2 * tensor.detach() - tensor


class MixedNEActor(Actor):
    """SAC's actor (the protagonist pi_theta) plus an adversary actor pi_omega of the same shape.

    While ``adversary_active`` (set by the ``mixedne-ld`` method during training phases) actions are
    ``(1 - delta) a_theta + delta a_omega``; otherwise the protagonist acts alone (delta = 0). The
    log-probability is the protagonist's: the entropy terms of SAC are the protagonist's.

    :param delta: the adversary's influence, in [0, 1] (paper 0.1)
    Other parameters: SB3's SAC ``Actor`` (the adversary gets the same, with its own features extractor).
    """

    def __init__(self, *args: Any, delta: float = 0.1, **kwargs: Any) -> None:
        if not 0.0 <= delta <= 1.0:
            raise ValueError(f"delta (the adversary's influence) must lie in [0, 1], got {delta}")
        if kwargs.get("use_sde", False):
            raise ValueError("MixedNEActor does not support use_sde=True (gSDE noise is per actor)")
        adversary_kwargs = {**kwargs, "features_extractor": copy.deepcopy(kwargs["features_extractor"])}
        super().__init__(*args, **kwargs)
        self.adversary = Actor(*args, **adversary_kwargs)
        self.delta = delta
        self.adversary_active = False

    def _mix(self, action: th.Tensor, adversary_action: th.Tensor) -> th.Tensor:
        return (1.0 - self.delta) * action + self.delta * adversary_action

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        action = super().forward(obs, deterministic)
        if not self.adversary_active:
            return action
        return self._mix(action, self.adversary(obs, deterministic))

    def action_log_prob(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        action, log_prob = super().action_log_prob(obs)
        if not self.adversary_active:
            return action, log_prob
        adversary_action = self.adversary(obs, deterministic=False)
        return self._mix(action, _reverse_gradient(adversary_action)), log_prob


class MixedNELD(AdversarialMethod):
    """The ``mixedne-ld`` method: one agent, its adversary actor on during its training phases.

    Each iteration the agent learns for ``episodes_per_agent`` episodes on the zero-force view (the
    adversary here perturbs actions, not the body). The agent must be built with ``MixedNEActor``
    and SGLD for its actor: ``MixedNELD.policy_kwargs("protagonist")`` gives those policy arguments
    (``UACERSAC("MlpPolicy", ...)`` takes them as they are, SB3's ``SAC`` with
    ``sb3_uacer.common.policies.ActorChoicePolicy``).

    :param delta: the adversary's influence (paper 0.1); overrides the actor's own value
    """

    name = "mixedne-ld"
    needs_adversary = False

    def __init__(self, delta: float = 0.1) -> None:
        if not 0.0 <= delta <= 1.0:
            raise ValueError(f"delta (the adversary's influence) must lie in [0, 1], got {delta}")
        self.delta = delta

    @classmethod
    def policy_kwargs(cls, agent: AgentName) -> dict[str, Any]:
        return {
            "actor_class": MixedNEActor,
            "actor_optimizer_class": PreconditionedSGLD,
            "actor_optimizer_kwargs": dict(SGLD_KWARGS),
        }

    def _actor(self, trainer: AdversarialTrainer) -> MixedNEActor:
        return trainer.protagonist.actor  # type: ignore[attr-defined,return-value]

    def setup(self, trainer: AdversarialTrainer) -> None:
        actor = getattr(trainer.protagonist, "actor", None)
        if not isinstance(actor, MixedNEActor):
            raise ValueError(
                "SAC MixedNE-LD needs an agent with an adversary actor: build it with "
                "policy_kwargs=MixedNELD.policy_kwargs('protagonist') (SB3's SAC: with ActorChoicePolicy), "
                f"got an actor of type {type(actor).__name__}"
            )
        actor.delta = self.delta

    def phases(self, trainer: AdversarialTrainer, iteration: int) -> list[Phase]:
        return [Phase("protagonist", trainer.episodes_per_agent)]

    def on_phase_start(self, trainer: AdversarialTrainer, phase: Phase, iteration: int) -> None:
        self._actor(trainer).adversary_active = True

    def on_phase_end(
        self,
        trainer: AdversarialTrainer,
        phase: Phase,
        iteration: int,
        episode_returns: list[float],
        discounted_returns: list[float],
    ) -> None:
        self._actor(trainer).adversary_active = False

    def state_dict(self) -> dict[str, Any]:
        return {"delta": self.delta}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.delta = state["delta"]


METHODS[MixedNELD.name] = MixedNELD
