"""A per-sample SAC temperature read from the observation (QARL's adversary), for SB3's SAC and UACERSAC.

QARL draws the adversary's entropy temperature per episode and appends it to the observation; the
adversary's SAC must use that alpha_i in its actor loss ``alpha_i log pi(a_i | s_i) - Q`` and in its
target ``Q' - alpha'_i log pi(a'_i | s'_i)``. Both terms are SAC's entropy coefficient times the
actor's log-probability, so an actor that returns ``alpha_i * log pi`` under a fixed coefficient of
1 gives exactly that, inside the algorithms' own gradient steps: SB3's ``SAC(ObservationTemperaturePolicy,
env, ent_coef=1.0)`` and ``UACERSAC(..., ent_coef="observation")`` share this one mechanism.
"""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.sac.policies import Actor

from sb3_uacer.common.policies import ActorChoicePolicy


def check_temperature_space(observation_space: spaces.Space) -> None:
    """The temperature is the last component of a 1-D Box observation, and it is never negative."""
    space = observation_space
    if not (isinstance(space, spaces.Box) and len(space.shape) == 1 and space.low[-1] >= 0):
        raise ValueError(
            "a temperature read from the observation needs a 1-D Box observation whose last component "
            f"(the temperature) is >= 0, got {space}"
        )


class ObservationTemperatureActor(Actor):
    """SAC's actor whose log-probabilities come weighted by the observation's last component."""

    def __init__(self, observation_space: spaces.Space, *args: Any, **kwargs: Any) -> None:
        check_temperature_space(observation_space)
        super().__init__(observation_space, *args, **kwargs)

    def action_log_prob(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        actions, log_prob = super().action_log_prob(obs)
        return actions, obs[:, -1] * log_prob  # type: ignore[index]


class ObservationTemperaturePolicy(ActorChoicePolicy):
    """SB3's SAC policy with ``ObservationTemperatureActor``: use with ``SAC(..., ent_coef=1.0)``."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        *args: Any,
        actor_class: type[Actor] = ObservationTemperatureActor,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            observation_space, action_space, lr_schedule, *args, actor_class=actor_class, **kwargs
        )


def observation_temperature_kwargs(policy_kwargs: dict[str, Any]) -> dict[str, Any]:
    """``policy_kwargs`` with ``ObservationTemperatureActor`` as the actor (a subclass given there stays).

    What ``ent_coef="observation"`` means for either algorithm, together with a coefficient fixed at 1.
    """
    actor_class = policy_kwargs.get("actor_class", ObservationTemperatureActor)
    if not issubclass(actor_class, ObservationTemperatureActor):
        raise ValueError(
            "ent_coef='observation' needs an ObservationTemperatureActor (or a subclass), got "
            f"policy_kwargs actor_class={actor_class!r}"
        )
    return {**policy_kwargs, "actor_class": actor_class}


def uses_observation_temperature(model: OffPolicyAlgorithm) -> bool:
    """Whether ``model`` is a SAC whose temperature is the observation's: the actor above, coefficient fixed at 1."""
    actor = getattr(model, "actor", None)
    if not isinstance(actor, ObservationTemperatureActor) or getattr(model, "log_ent_coef", None) is not None:
        return False
    return float(model.ent_coef_tensor) == 1.0  # type: ignore[attr-defined]
