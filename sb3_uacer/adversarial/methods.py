"""Robust adversarial methods as pluggable objects: what one iteration of the trainer consists of.

The trainer's loop is the same for every method; a method says which agent learns for how many
episodes in each iteration and may keep state of its own (saved with the trainer's checkpoints).
UACER is not a method: it is the choice of ``UACERSAC`` for the agents, on any method.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Literal, Protocol

from stable_baselines3.common.callbacks import BaseCallback

from sb3_uacer.common.registry import resolve

if TYPE_CHECKING:
    from sb3_uacer.adversarial.trainer import AdversarialTrainer

AgentName = Literal["protagonist", "adversary"]


@dataclass(frozen=True)
class Phase:
    """One agent learns for ``n_episodes`` episodes while the other is frozen."""

    agent: AgentName
    n_episodes: int


class HasPolicyKwargs(Protocol):
    """A method class (the abstract ``AdversarialMethod`` too, for no extra arguments) or instance, where
    only its ``policy_kwargs`` are needed."""

    def policy_kwargs(self, agent: AgentName) -> dict[str, Any]: ...


class AdversarialMethod(ABC):
    """The schedule of an iteration, plus hooks for methods with state of their own."""

    name: ClassVar[str]
    needs_adversary: ClassVar[bool] = True
    """Whether the method trains a learned adversary (the trainer checks that one is given)."""
    legacy_kwargs: ClassVar[dict[str, Any]] = {}
    """Options added after runs were made, with the value those runs used: what a checkpoint or a
    run's ``config.json`` that lacks the key ran with (so that such a run can still be resumed)."""

    @abstractmethod
    def phases(self, trainer: AdversarialTrainer, iteration: int) -> list[Phase]:
        """The phases of ``iteration`` (1-based), in order."""

    @classmethod
    def policy_kwargs(cls, agent: AgentName) -> dict[str, Any]:
        """Policy arguments that the method's ``agent`` must be built with (e.g. another actor class)."""
        return {}

    def check_settings(self, task_name: str, settings: Mapping[AgentName, Mapping[str, Any]]) -> None:
        """Raise a ValueError if agents built with ``settings`` (each agent's algorithm arguments, as a
        config gives them) cannot learn ``task_name`` with this method: a config's check before anything
        is built (``setup`` checks the models themselves)."""

    def setup(self, trainer: AdversarialTrainer) -> None:
        """Called once before the first iteration (also after a resume)."""

    def callbacks(self, trainer: AdversarialTrainer, phase: Phase, iteration: int) -> list[BaseCallback]:
        """SB3 callbacks of the method for ``phase``'s ``learn()``, run before the user's callbacks."""
        return []

    def on_phase_start(self, trainer: AdversarialTrainer, phase: Phase, iteration: int) -> None:
        """Called before the phase's agent starts to learn."""

    def on_phase_end(
        self,
        trainer: AdversarialTrainer,
        phase: Phase,
        iteration: int,
        episode_returns: list[float],
        discounted_returns: list[float],
    ) -> None:
        """Called after the phase with the learner's undiscounted episode returns and the protagonist's
        discounted ones (from the shared task reward, so also in the adversary's phases)."""

    def state_dict(self) -> dict[str, Any]:
        """JSON-serialisable state for checkpoints."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` returned."""


class RARL(AdversarialMethod):
    """RARL (Pinto et al., 2017): each iteration the adversary learns against the frozen protagonist,
    then the protagonist against the frozen adversary (or the other way round)."""

    name = "rarl"

    def phases(self, trainer: AdversarialTrainer, iteration: int) -> list[Phase]:
        episodes = trainer.episodes_per_agent
        order: list[AgentName] = ["adversary", "protagonist"]
        if not trainer.adversary_first:
            order.reverse()
        return [Phase(agent, episodes) for agent in order]


class PlainSAC(AdversarialMethod):
    """The non-adversarial baseline: the protagonist learns alone on the zero-force view, for as many
    episodes per iteration as a protagonist gets under RARL."""

    name = "sac"
    needs_adversary = False

    def phases(self, trainer: AdversarialTrainer, iteration: int) -> list[Phase]:
        return [Phase("protagonist", trainer.episodes_per_agent)]


METHODS: dict[str, type[AdversarialMethod]] = {"rarl": RARL, "sac": PlainSAC}
"""Method names accepted by ``AdversarialTrainer(method=...)``; modules of other methods add theirs."""


def make_method(method: str | AdversarialMethod, **kwargs: Any) -> AdversarialMethod:
    """Resolve a method name (with its keyword arguments) or pass an instance through."""
    return resolve(method, AdversarialMethod, METHODS, "method", "RARL()", **kwargs)
