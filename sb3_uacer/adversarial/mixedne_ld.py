"""SAC MixedNE-LD (Kamalaruban et al., NeurIPS 2020): an action adversary inside the agent, Langevin-trained.

One agent holds a protagonist actor pi_theta and an adversary actor pi_omega that share the critic(s).
The executed and stored action is ``(1 - delta) a_theta + delta a_omega`` (delta 0.1); the critics
learn its value as usual. Both actors are optimised with preconditioned SGLD (``PreconditionedSGLD``:
RMSProp 0.999, eps 1e-8, thermal noise decaying from 1e-3, below), the critics with Adam. At
evaluation delta = 0: the protagonist acts alone.

The adversary follows the reference ``sac_ld.py`` (AryamanReddi99/quantal-adversarial-rl, the code
the UACER experiments were built on):

- its actions are bounded by the force adversary's limit F (the task's ``max_force``):
  ``a_omega = F tanh(u)``;
- it has its own learned entropy temperature alpha_omega (initial 0.005, its own Adam, target
  entropy -dim(A)), logged as ``train/adversary_ent_coef``, and minimises
  ``alpha_omega log pi_omega(a_omega | s) + Q(s, (1 - delta) a_theta + delta a_omega)``;
- the two actors are updated one after the other on the same batch, each on a fresh sample of both
  actors' actions: the protagonist first (SAC's own actor step, the adversary's part of the action
  held fixed), then the adversary (against the updated protagonist), then alpha_omega.

All of it lives in the actor (``MixedNEActor``), so SB3's ``SAC`` and ``UACERSAC`` (K critics, TDU
aggregate) run it through their own, unchanged gradient steps: the actor's optimiser is wrapped so
that SAC's ``actor.optimizer.step()`` takes the protagonist's SGLD step and then the adversary's
update, with the Q function (SAC's min over its two critics, UACERSAC's aggregate) that the
``mixedne-ld`` method binds at setup.

The actors' SGLD settings are the reference code's (``REFERENCE_SGLD_KWARGS``; the method's
``policy_kwargs`` give them), which differ from the paper's table (``PAPER_SGLD_KWARGS``):

- its thermal noise is decayed twice: by the optimiser, ``(1 - 5e-5)^t`` over its own steps t, and by
  ``sac_ld.py``, which after every gradient step j (critic-only ones included) overwrites the
  optimiser's base noise with ``1e-3 (1 - 5e-5)^(j / 2)``. The actors step from the ~667th gradient
  step on (from 5000 transitions, updates from 3000, one per 3 env steps), so at the actors' step t
  the noise is ``1e-3 (1 - 5e-5)^(1.5 t + 333)``: ``noise_time_scale=1.5`` from ``noise=9.835e-4``.
  The paper writes ``1e-3 (1 - 5e-5)^t``;
- its SGLD learning rate decays as ``(1 - 1e-5)^t`` (``lr_decay=1e-5``; the paper lists no decay), and
  its actor learning rate is 3e-4 (``setup_sgld_sac_agent.py``; the paper's table gives 1e-4 for
  "SAC and SAC MixedNE-LD"): the shipped configs set ``learning_rate: 3e-4``.

The mix is the reference's in the env's units: ``(1 - delta) a_theta + delta F tanh(u)`` with
``a_theta`` the protagonist's action in its action space, so on a protagonist action space other than
[-1, 1] the adversary's share is still delta F, not delta F times the half-range.

Its TD target draws the "adversary" part of the next action from the protagonist's policy too
(``_next_q``: two protagonist samples mixed, no adversary in the target); ``target_mix="reference"``
(the default) does the same, ``target_mix="adversary"`` mixes in the adversary's sample instead.

A deliberate difference from the reference, SB3's order: it updates both actors (and their
temperatures, from a fresh sample after the protagonist's step) before the critic in each step, so
its TD target uses the updated temperature; SB3 updates the critic first, and the protagonist's
temperature from the sample of its actor loss.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar

import torch as th
from stable_baselines3.common.type_aliases import PyTorchObs
from stable_baselines3.sac.policies import Actor

from sb3_uacer.adversarial.methods import METHODS, AgentName, Phase, PlainSAC
from sb3_uacer.adversarial.sgld import PreconditionedSGLD
from sb3_uacer.common.checks import is_number
from sb3_uacer.common.registry import check_choice

if TYPE_CHECKING:
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    from sb3_uacer.adversarial.trainer import AdversarialTrainer

PAPER_SGLD_KWARGS: dict[str, float] = {"beta": 0.999, "eps": 1e-8, "noise": 1e-3, "noise_decay": 5e-5}
"""The paper table's SGLD settings for both actors (the learning rate is the agent's actor learning rate)."""

REFERENCE_SGLD_KWARGS: dict[str, float] = {
    **PAPER_SGLD_KWARGS,
    "noise": 9.835e-4,  # 1e-3 (1 - 5e-5)^333: the reference's decay over its ~667 critic-only steps
    "noise_time_scale": 1.5,
    "lr_decay": 1e-5,
}
"""The reference code's SGLD settings (see the module docstring), what ``MixedNELD.policy_kwargs`` gives."""

TARGET_MIXES = ("reference", "adversary")
"""What the TD target's next action mixes (``MixedNELD``'s ``target_mix``)."""

QFunction = Callable[[PyTorchObs, th.Tensor], th.Tensor]
"""``(observations, actions) -> Q`` of shape (batch,), as the agent's actor loss uses it."""


class SequentialActorsOptimizer:
    """The actor optimiser of ``MixedNEActor``: one ``step()`` updates the protagonist, then the adversary.

    ``param_groups``, ``state`` and ``defaults`` are the wrapped SGLD optimiser's (it holds both
    actors' parameters; a step moves only those with a gradient), so SB3's learning-rate updates
    reach both actors. ``state_dict()`` holds the SGLD state and the adversary temperature's Adam.
    """

    def __init__(self, actor: MixedNEActor, inner: th.optim.Optimizer) -> None:
        self.actor = actor
        self.inner = inner
        self.temperature_optimizer = th.optim.Adam(
            [actor.log_adversary_ent_coef], lr=actor.adversary_ent_coef_learning_rate
        )

    @property
    def param_groups(self) -> list[dict[str, Any]]:
        return self.inner.param_groups

    @property
    def state(self) -> Any:
        return self.inner.state

    @property
    def defaults(self) -> dict[str, Any]:
        return self.inner.defaults

    def zero_grad(self, set_to_none: bool = True) -> None:
        self.inner.zero_grad(set_to_none=set_to_none)

    def step(self, closure: Callable[[], float] | None = None) -> None:
        """The protagonist's step on the gradients SAC computed, then the adversary's update."""
        self.inner.step(closure)
        if self.actor.adversary_active and self.actor.batch_observations is not None:
            self.actor.adversary_update(self)

    def state_dict(self) -> dict[str, Any]:
        return {"actors": self.inner.state_dict(), "temperature": self.temperature_optimizer.state_dict()}

    def load_state_dict(self, state_dict: dict[str, Any], strict: bool = True) -> None:
        """Restore both optimisers (``strict`` is accepted for SB3's loader and ignored, as torch does)."""
        self.inner.load_state_dict(state_dict["actors"])
        self.temperature_optimizer.load_state_dict(state_dict["temperature"])


class MixedNEActor(Actor):
    """SAC's actor (the protagonist pi_theta) plus an adversary actor pi_omega of the same shape.

    While ``adversary_active`` (set by the ``mixedne-ld`` method during training phases) actions are
    ``(1 - delta) a_theta + delta a_omega``, ``a_omega`` in ``[-adversary_bound, adversary_bound]``;
    otherwise the protagonist acts alone (delta = 0). The log-probability is the protagonist's: the
    entropy terms of SAC's own losses are the protagonist's.

    :param delta: the adversary's influence, in [0, 1] (paper 0.1)
    :param adversary_bound: F, the bound of the adversary's actions (the ``mixedne-ld`` method sets
        the task's force limit)
    :param adversary_ent_coef: the adversary's initial entropy temperature (reference 0.005)
    :param adversary_ent_coef_learning_rate: its Adam learning rate (reference: the temperature lr, 3e-4)
    Other parameters: SB3's SAC ``Actor`` (the adversary gets the same, with its own features extractor).
    """

    _action_half: th.Tensor  # buffers (register_buffer in __init__)
    _center_over_half: th.Tensor

    def __init__(
        self,
        *args: Any,
        delta: float = 0.1,
        adversary_bound: float = 1.0,
        adversary_ent_coef: float = 0.005,
        adversary_ent_coef_learning_rate: float = 3e-4,
        **kwargs: Any,
    ) -> None:
        if not (is_number(delta) and 0.0 <= delta <= 1.0):
            raise ValueError(f"delta (the adversary's influence) must be a number in [0, 1], got {delta!r}")
        if not (
            is_number(adversary_ent_coef) and math.isfinite(adversary_ent_coef) and adversary_ent_coef > 0
        ):
            raise ValueError(f"adversary_ent_coef must be a finite number > 0, got {adversary_ent_coef}")
        if kwargs.get("use_sde", False):
            raise ValueError("MixedNEActor does not support use_sde=True (gSDE noise is per actor)")
        adversary_kwargs = {**kwargs, "features_extractor": copy.deepcopy(kwargs["features_extractor"])}
        super().__init__(*args, **kwargs)
        self.adversary = Actor(*args, **adversary_kwargs)
        self.delta = delta
        self.adversary_bound = adversary_bound
        self.adversary_ent_coef_learning_rate = adversary_ent_coef_learning_rate
        self.log_adversary_ent_coef = th.nn.Parameter(th.tensor(math.log(adversary_ent_coef)))
        self.target_entropy = -float(self.action_space.shape[0])
        low = th.as_tensor(self.action_space.low, dtype=th.float32)
        high = th.as_tensor(self.action_space.high, dtype=th.float32)
        self.register_buffer("_action_half", (high - low) / 2, persistent=False)
        self.register_buffer("_center_over_half", (high + low) / (high - low), persistent=False)
        self.adversary_active = False
        self.target_mix = "reference"
        self.q_function: QFunction | None = None
        self.batch_observations: PyTorchObs | None = None
        self._optimizer: SequentialActorsOptimizer | None = None

    @property  # type: ignore[override]  # SB3's BaseModel types it a torch Optimizer; this one wraps one
    def optimizer(self) -> SequentialActorsOptimizer:
        assert self._optimizer is not None, "the policy sets the actor's optimizer when it is built"
        return self._optimizer

    @optimizer.setter
    def optimizer(self, optimizer: th.optim.Optimizer) -> None:
        self._optimizer = SequentialActorsOptimizer(self, optimizer)

    @property
    def adversary_ent_coef(self) -> float:
        return float(self.log_adversary_ent_coef.detach().exp())

    def _mix(self, action: th.Tensor, adversary_action: th.Tensor) -> th.Tensor:
        """``(1 - delta) a + delta F u`` in the env's units, written in the normalised space SB3 acts in.

        With the protagonist's box ``center +- half``, an env action ``center + half a``, so the mix
        is ``(1 - delta) a + (delta F u - delta center) / half`` there ([-1, 1]: ``... + delta F u``).
        """
        scale = (self.delta * self.adversary_bound) / self._action_half
        return (1.0 - self.delta) * action + scale * adversary_action - self.delta * self._center_over_half

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        action = super().forward(obs, deterministic)
        if not self.adversary_active:
            return action
        return self._mix(action, self.adversary(obs, deterministic))

    def action_log_prob(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        """The mixed action (the adversary's part fixed: this is the protagonist's update) and log pi_theta.

        A call with gradients enabled is the actor-loss batch of SAC's gradient step: its
        observations are kept for the adversary's update that follows the protagonist's step. A call
        without is the TD target's next action: with ``target_mix="reference"`` the mix of two
        protagonist samples, as the reference's ``_next_q``.
        """
        action, log_prob = super().action_log_prob(obs)
        if not self.adversary_active:
            return action, log_prob
        if th.is_grad_enabled():
            self.batch_observations = obs
        elif self.target_mix == "reference":
            second, _ = super().action_log_prob(obs)
            return (1.0 - self.delta) * action + self.delta * second, log_prob
        return self._mix(action, self.adversary(obs).detach()), log_prob

    def adversary_loss(self, obs: PyTorchObs, q_function: QFunction) -> tuple[th.Tensor, th.Tensor]:
        """``mean(alpha_omega log pi_omega + Q(s, a_mix))`` on fresh samples of both actors, and log pi_omega."""
        with th.no_grad():  # the protagonist's part is held fixed
            action, _ = super().action_log_prob(obs)
        adversary_action, adversary_log_prob = self.adversary.action_log_prob(obs)
        q_value = q_function(obs, self._mix(action, adversary_action))
        alpha = self.log_adversary_ent_coef.detach().exp()
        return (alpha * adversary_log_prob + q_value).mean(), adversary_log_prob

    def adversary_update(self, optimizer: SequentialActorsOptimizer) -> None:
        """The adversary's SGLD step on ``adversary_loss``, then its temperature's Adam step."""
        if self.q_function is None:
            raise RuntimeError(
                "MixedNEActor: no Q function for the adversary's update; the mixedne-ld method binds "
                "it (AdversarialTrainer(..., method='mixedne-ld'))"
            )
        obs, self.batch_observations = self.batch_observations, None
        if obs is None:
            raise RuntimeError(
                "MixedNEActor: no actor-loss batch for the adversary's update; it follows the protagonist's "
                "step in SequentialActorsOptimizer.step()"
            )
        loss, log_prob = self.adversary_loss(obs, self.q_function)
        optimizer.inner.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.inner.step()
        optimizer.inner.zero_grad(set_to_none=True)
        temperature_loss = -(self.log_adversary_ent_coef * (log_prob.detach() + self.target_entropy)).mean()
        optimizer.temperature_optimizer.zero_grad()
        temperature_loss.backward()
        optimizer.temperature_optimizer.step()
        self.log_adversary_ent_coef.grad = None


def q_function_of(model: OffPolicyAlgorithm) -> QFunction:
    """The Q of the model's own actor loss: UACERSAC's aggregate of its K critics, SAC's min of two."""
    aggregation = getattr(model, "aggregation", None)
    if aggregation is not None:

        def aggregate(obs: PyTorchObs, action: th.Tensor) -> th.Tensor:
            members = model.critic(obs, action, detach_weights=True)  # type: ignore[attr-defined]
            return aggregation(members, model.training_progress)  # type: ignore[attr-defined]

        return aggregate

    def minimum(obs: PyTorchObs, action: th.Tensor) -> th.Tensor:
        return th.cat(model.critic(obs, action), dim=1).min(dim=1).values  # type: ignore[attr-defined]

    return minimum


class MixedNELD(PlainSAC):
    """The ``mixedne-ld`` method: one agent, its adversary actor on during its training phases.

    Each iteration the agent learns for ``episodes_per_agent`` episodes on the zero-force view (the
    adversary here perturbs actions, not the body). The agent must be built with ``MixedNEActor``
    and SGLD for its actor: ``MixedNELD.policy_kwargs("protagonist")`` gives those policy arguments
    (``UACERSAC("MlpPolicy", ...)`` takes them as they are, SB3's ``SAC`` with
    ``sb3_uacer.common.policies.ActorChoicePolicy``).

    Logged per phase: ``train/adversary_ent_coef``, the adversary's entropy temperature.

    :param delta: the adversary's influence (paper 0.1); overrides the actor's own value
    :param adversary_bound: the bound F of the adversary's actions; ``None``: the task's adversary
        force limit (``max_force``), as the reference ``sac_ld.py`` bounds it by the force adversary's
    :param target_mix: the TD target's next action: ``"reference"`` (two protagonist samples mixed, as
        ``sac_ld.py``'s ``_next_q``) or ``"adversary"`` (the protagonist's and the adversary's samples)
    """

    name = "mixedne-ld"
    legacy_kwargs: ClassVar[dict[str, Any]] = {"target_mix": "adversary"}

    def __init__(
        self, delta: float = 0.1, adversary_bound: float | None = None, target_mix: str = "reference"
    ) -> None:
        if not (is_number(delta) and 0.0 <= delta <= 1.0):
            raise ValueError(f"delta (the adversary's influence) must be a number in [0, 1], got {delta!r}")
        if adversary_bound is not None and not (
            is_number(adversary_bound) and math.isfinite(adversary_bound) and adversary_bound >= 0
        ):
            raise ValueError(
                f"adversary_bound must be None (the task's max_force) or a finite number >= 0, got {adversary_bound!r}"
            )
        self.delta = delta
        self.adversary_bound = adversary_bound
        self.target_mix = check_choice("target_mix", target_mix, TARGET_MIXES)

    @classmethod
    def policy_kwargs(cls, agent: AgentName) -> dict[str, Any]:
        return {
            "actor_class": MixedNEActor,
            "actor_optimizer_class": PreconditionedSGLD,
            "actor_optimizer_kwargs": dict(REFERENCE_SGLD_KWARGS),
        }

    def _actor(self, trainer: AdversarialTrainer) -> MixedNEActor:
        return trainer.protagonist.actor  # type: ignore[return-value]

    def setup(self, trainer: AdversarialTrainer) -> None:
        actor = getattr(trainer.protagonist, "actor", None)
        if not isinstance(actor, MixedNEActor):
            raise ValueError(
                "SAC MixedNE-LD needs an agent with an adversary actor: build it with "
                "policy_kwargs=MixedNELD.policy_kwargs('protagonist') (SB3's SAC: with ActorChoicePolicy), "
                f"got an actor of type {type(actor).__name__}"
            )
        actor.delta = self.delta
        actor.target_mix = self.target_mix
        bound = self.adversary_bound
        actor.adversary_bound = float(
            trainer.protagonist_view.shared_env.max_force if bound is None else bound
        )
        actor.q_function = q_function_of(trainer.protagonist)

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
        actor = self._actor(trainer)
        actor.adversary_active = False
        actor.batch_observations = None
        trainer.protagonist.logger.record("train/adversary_ent_coef", actor.adversary_ent_coef)

    def state_dict(self) -> dict[str, Any]:
        return {"delta": self.delta, "adversary_bound": self.adversary_bound, "target_mix": self.target_mix}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.delta = state["delta"]
        self.adversary_bound = state["adversary_bound"]
        self.target_mix = state.get("target_mix", self.legacy_kwargs["target_mix"])


METHODS[MixedNELD.name] = MixedNELD
