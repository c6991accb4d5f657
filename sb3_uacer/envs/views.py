"""Single-agent Gymnasium views of a shared env, so any SB3 model can learn either side unchanged.

Each view owns its own shared env (SB3 models must not share an env instance) and runs the other
side's frozen policy inside ``step``. The adversarial trainer builds both models on two views and then
wires each model in as the other view's opponent with :meth:`OpponentView.set_opponent`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_uacer.common.vec_normalize import normalized_observation
from sb3_uacer.envs.core import AdversarialEnv
from sb3_uacer.envs.registration import make_shared_env


@runtime_checkable
class Predictor(Protocol):
    """Anything with SB3's ``predict`` (an algorithm or a policy)."""

    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]: ...


Policy = Callable[[np.ndarray], np.ndarray]
Opponent = Predictor | Policy


class _PredictorPolicy:
    """Adapts an SB3 model to an observation -> action callable (normalised as it learned, under VecNormalize)."""

    def __init__(self, model: Predictor, deterministic: bool) -> None:
        self.model = model
        self.deterministic = deterministic

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return self.model.predict(
            normalized_observation(self.model, observation), deterministic=self.deterministic
        )[0]


class _ConstantPolicy:
    """The action of a missing opponent (a fresh copy each step: callers may keep or modify ``info``)."""

    def __init__(self, action: np.ndarray) -> None:
        self.action = action

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return self.action.copy()


class OpponentView(gym.Env[np.ndarray, np.ndarray]):
    """One side of a shared env; the other side is played by a frozen opponent.

    :param task: a task name or shared-env id (made with ``overrides``), or a factory returning a new
        :class:`~sb3_uacer.envs.core.AdversarialEnv` that this view will own.
    :param opponent: the other side's policy: an SB3 model (its ``predict`` is used) or any callable
        observation -> action. None: the neutral opponent of the role (see the subclasses).
    :param deterministic: whether an SB3 opponent acts deterministically (default: it samples, as a
        frozen opponent does while the other side trains in RARL and QARL).
    :param overrides: keyword overrides of the task (``max_force``, ``bodies``, ``horizon``, ...).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"]}
    is_protagonist: ClassVar[bool]

    def __init__(
        self,
        task: str | Callable[[], AdversarialEnv],
        opponent: Opponent | None = None,
        deterministic: bool = False,
        **overrides: Any,
    ) -> None:
        if isinstance(task, str):
            shared_env = make_shared_env(task, **overrides)
        elif overrides:
            raise TypeError(
                f"overrides {sorted(overrides)} need a task name; a factory configures its own env"
            )
        elif not callable(task):
            raise TypeError(
                f"task must be a task name or a factory of AdversarialEnvs (see sb3_uacer.envs.TASKS), got {task!r}"
            )
        else:
            shared_env = task()
        if not isinstance(shared_env, AdversarialEnv):
            raise TypeError(
                f"the task factory must return an AdversarialEnv, got {type(shared_env).__name__}"
            )
        self.shared_env = shared_env
        self.observation_space = shared_env.observation_space
        sides = (shared_env.protagonist_action_space, shared_env.adversary_action_space)
        self.opponent_action_space: spaces.Box
        self.action_space, self.opponent_action_space = sides if self.is_protagonist else sides[::-1]
        self._opponent_action_key = "adversary_action" if self.is_protagonist else "protagonist_action"
        self._reward_sign = 1.0 if self.is_protagonist else -1.0
        self.render_mode = shared_env.render_mode
        self.metadata = shared_env.metadata
        self._observation: np.ndarray | None = None
        self.set_opponent(opponent, deterministic)

    def set_opponent(self, opponent: Opponent | None, deterministic: bool = False) -> None:
        """Let ``opponent`` play the other side from the next step on (None: the neutral opponent).

        The opponent sees the raw observation the learning side gets; an opponent that needs more (e.g.
        QARL's temperature appended) is a callable that adds it before calling its model.
        """
        if opponent is None:
            space = self.opponent_action_space
            self._policy: Policy = _ConstantPolicy((space.low + space.high) / 2)
        elif isinstance(opponent, Predictor):
            self._policy = _PredictorPolicy(opponent, deterministic)
        elif callable(opponent):
            self._policy = opponent
        else:
            raise TypeError(
                f"opponent must be an SB3 model (with predict), a callable observation -> action, or None; "
                f"got {type(opponent).__name__}"
            )
        self.opponent = opponent

    @property
    def has_opponent(self) -> bool:
        return self.opponent is not None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._observation, info = self.shared_env.reset(seed=seed, options=options)
        return self._observation, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Ask the opponent for its action on the current observation, then step the shared env once."""
        if self._observation is None:
            raise RuntimeError(f"{self.shared_env.task_name}: call reset() before step()")
        opponent_action = self._policy(self._observation)
        if self.is_protagonist:
            step = self.shared_env.step(action, opponent_action)
        else:
            step = self.shared_env.step(opponent_action, action)
        observation, reward, terminated, truncated, info = step
        self._observation = observation
        info[self._opponent_action_key] = opponent_action
        info["task_reward"] = reward
        return observation, self._reward_sign * reward, terminated, truncated, info

    def render(self) -> Any:
        return self.shared_env.render()

    def close(self) -> None:
        self.shared_env.close()


class ProtagonistView(OpponentView):
    """The protagonist's task: reward ``r``; the opponent is the adversary.

    With no opponent no force is applied, so this is the plain task (the SAC baseline, evaluation).
    ``info`` carries ``"adversary_action"`` and ``"task_reward"``.
    """

    is_protagonist = True


class AdversaryView(OpponentView):
    """The adversary's task: reward ``-r``; the opponent is the protagonist.

    With no opponent the protagonist takes the centre of its action space (zero for every registered
    task) on every step: a passive protagonist, enough for smoke tests and ``check_env``, but no
    training partner, so the trainer must set one (``has_opponent`` tells). ``info`` carries
    ``"protagonist_action"`` and ``"task_reward"`` (``r``, the protagonist's reward).
    """

    is_protagonist = False


def shared_env_of(env: gym.Env) -> AdversarialEnv:
    """The shared env behind ``env``: a shared env, a view, or either inside Gymnasium wrappers."""
    unwrapped = env.unwrapped
    shared_env = unwrapped.shared_env if isinstance(unwrapped, OpponentView) else unwrapped
    if not isinstance(shared_env, AdversarialEnv):
        raise TypeError(f"expected a shared env or a view of one, got {type(unwrapped).__name__}")
    return shared_env
