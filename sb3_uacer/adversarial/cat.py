"""CAT: curriculum adversarial training against the MAS action adversary (no learned adversary).

The MAS adversary perturbs each action the protagonist executes. It follows the reference MAS
(``src/mushroom_rl_extensions/algorithms/other/mas.py`` of AryamanReddi99/quantal-adversarial-rl,
the code the UACER experiments were built on): starting from the protagonist's action ``a0`` it
takes gradient-descent steps on the protagonist's per-component policy **density** ``p_i(a_i | s)``
(not its log; learning rate 3), two steps and then up to 25 more while some **component** still
moves by more than 1e-3 (an infinity-norm test), and projects the total change ``a - a0`` onto
the L2 ball of radius B **once, at the end**. The budget follows the reference ``mas_experiment.py``
curriculum, its per-iteration table: 0 for the first 20% of the iterations, ``linspace(0, B*)`` over
the next 60%, then B*, where B* is the task's adversary force limit (``new_adv_max_force`` there;
here the task's ``max_force``). It works in the normalised action space [-1, 1]^d in which SB3's SAC
squashes its actions and stores them (the dm_control tasks' own action space).

The density is, by default (``density="reference"``), the reference's: the Gaussian
``N(mu_i, sigma_i)`` of the policy's *pre-squash* action (MushroomRL's ``SACPolicy.distribution``)
evaluated at the *squashed* action ``a_i`` in [-1, 1] (for the dm_control tasks the reference's
executed action ``tanh(u)``; on other bounds, as Pendulum's [-2, 2], the reference would take the
unnormalised action, here it is always the normalised one). ``density="squashed"`` uses instead
the density the policy samples from, the tanh-squashed Gaussian at ``a_i``.

The mechanism is model-agnostic (SB3's ``SAC``, ``UACERSAC``, any SAC-style actor), since SB3
samples the action before it steps the env: during the protagonist's training phases its env is
wrapped in ``MASActionEnv``, which executes the perturbed action, and ``StoreExecutedAction``
writes that action over the sampled one before SB3 stores the transition. As in the reference
(``mas_core.py`` adds the perturbation to the protagonist's action in place, so that its replay
memory stores the sum), the stored action is the perturbed one **unclipped**: it may leave [-1, 1]
by up to B. The env executes it clipped to the action bounds, which is what the simulator does with
the reference's unclipped one (MuJoCo clamps the controls to their range, Pendulum clips its
torque), and keeps out-of-range controls out of the control costs of Gymnasium's MuJoCo tasks.
Outside those phases the env is the plain one again, so evaluation (``predict``) is never perturbed.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.distributions import DiagGaussianDistribution, StateDependentNoiseDistribution
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from sb3_uacer.adversarial.methods import METHODS, Phase, PlainSAC
from sb3_uacer.common.checks import check_bool, check_count, is_number
from sb3_uacer.common.registry import check_choice

if TYPE_CHECKING:
    from sb3_uacer.adversarial.trainer import AdversarialTrainer

_EDGE = 1e-6
"""Distance from +-1 at which the squashed density is evaluated: atanh (inverting tanh) diverges at +-1."""

DENSITIES = ("reference", "squashed")
"""The per-component densities the MAS adversary can descend (``MASAdversary``'s ``density``)."""


class MASAdversary:
    """The MAS perturbation of a SAC-style actor's actions (a squashed Gaussian over [-1, 1]^d).

    Per row (rows are independent): ``a_1 = a_0 - lr grad p(a_0)``, ``a_2 = a_1 - lr grad p(a_1)``,
    then further steps while ``max_i |a_{j+1, i} - a_{j, i}| > tolerance`` and at most ``max_steps``
    of them; the result is ``a_0 + proj_B(a_last - a_0)``, ``proj_B`` the projection onto the L2 ball
    of radius B, not clipped to the action bounds (as the reference's; ``MASActionEnv`` clips what it
    executes). ``grad p`` is the gradient of the per-component densities
    ``p_i(a_i | s)``, each with respect to its own component, as the reference's diagonal Jacobian.

    ``p_i`` (``density``):

    - ``"reference"`` (default, as the reference): ``N(a_i; mu_i, sigma_i)``, the Gaussian of the
      pre-squash action evaluated at the action in [-1, 1]; defined everywhere, so the descent
      needs no clamping, and ``grad_i p = -N(a_i; mu_i, sigma_i) (a_i - mu_i) / sigma_i^2``;
    - ``"squashed"``: the density the policy samples from, the tanh-squashed Gaussian
      ``N(atanh a_i; mu_i, sigma_i) / (1 - a_i^2)`` (evaluated within 1e-6 of +-1, where atanh
      diverges).

    :param policy: the protagonist's SB3 policy (its ``actor`` gives the density; its device is used)
    :param learning_rate: gradient-descent step size on the action (reference 3)
    :param max_steps: most descent steps after the first two (reference 25)
    :param tolerance: stop once no component moved by more than this in a step (reference 1e-3)
    :param density: ``"reference"`` or ``"squashed"``, the per-component density descended (above)
    """

    def __init__(
        self,
        policy: BasePolicy,
        learning_rate: float = 3.0,
        max_steps: int = 25,
        tolerance: float = 1e-3,
        density: str = "reference",
    ) -> None:
        self.policy = policy
        self.learning_rate = learning_rate
        self.max_steps = max_steps
        self.tolerance = tolerance
        self.density = check_choice("density", density, DENSITIES)

    def perturb(
        self, observation: np.ndarray, action: np.ndarray, radius: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The perturbed actions of a batch (unclipped), and how many descent steps each took (2 to 2 + max_steps).

        :param observation: the observations (a batch, as the policy takes them)
        :param action: the protagonist's actions there, normalised to [-1, 1], shape (batch, d)
        :param radius: B, the largest L2 norm of the change
        """
        step = self._descent_step(observation)
        original = np.asarray(action, dtype=np.float32)
        current = step(original)
        active = np.ones(len(current), dtype=bool)
        steps = np.ones(len(current), dtype=np.int64)
        for _ in range(self.max_steps + 1):
            stepped = np.where(active[:, None], step(current), current)
            moved = np.abs(stepped - current).max(axis=1)
            steps += active
            current = stepped
            active &= moved > self.tolerance
            if not active.any():
                break
        change = _project_onto_ball(current - original, radius)
        return original + change, steps

    def _descent_step(self, observation: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """``a -> a - lr grad p(a)`` at ``observation``'s distribution, on float32 host arrays.

        The loop of a perturbation is a few dozen elementwise ops on (batch, d) arrays, cheaper on the
        host than as torch ops (or device round trips); only the squashed density needs autograd.
        """
        distribution = self._distribution(observation)
        if self.density == "reference":
            # d/da N(a; mu, sigma) = -N(a; mu, sigma) (a - mu) / sigma^2, so a step is
            # a + lr / (sigma^3 sqrt(2 pi)) exp(-(a - mu)^2 / (2 sigma^2)) (a - mu)
            gaussian = distribution.distribution
            mean = gaussian.loc.cpu().numpy()
            std = gaussian.scale.cpu().numpy()
            factor = (self.learning_rate / np.sqrt(2.0 * np.pi)) / std**3
            exponent = np.float32(-0.5) / (std * std)

            def reference_step(current: np.ndarray) -> np.ndarray:
                offset = current - mean
                return current + factor * np.exp(exponent * offset * offset) * offset

            return reference_step

        device = self.policy.device

        def squashed_step(current: np.ndarray) -> np.ndarray:
            with th.enable_grad():
                candidate = th.as_tensor(current, device=device).requires_grad_(True)
                edge = candidate.clamp(-1.0 + _EDGE, 1.0 - _EDGE)
                density = component_log_density(distribution, edge).exp()
                (gradient,) = th.autograd.grad(density.sum(), candidate)
            return current - self.learning_rate * gradient.cpu().numpy()

        return squashed_step

    def _distribution(
        self, observation: np.ndarray
    ) -> DiagGaussianDistribution | StateDependentNoiseDistribution:
        """The actor's action distribution at ``observation``, detached from its parameters.

        A copy: the actor's own distribution object is the one its next forward pass fills in.
        """
        actor: Any = self.policy.actor  # any actor with SB3's get_action_dist_params (CAT.setup checks)
        obs, _ = self.policy.obs_to_tensor(observation)
        with th.no_grad():
            mean, log_std, kwargs = actor.get_action_dist_params(obs)
        return copy.copy(actor.action_dist).proba_distribution(mean, log_std, **kwargs)


def component_log_density(
    distribution: DiagGaussianDistribution | StateDependentNoiseDistribution, action: th.Tensor
) -> th.Tensor:
    """``log p_i(a_i | s)`` per component of a tanh-squashed diagonal Gaussian, shape (batch, d).

    ``log N(atanh a_i; mu_i, sigma_i) - log(1 - a_i^2)``: SB3's ``log_prob`` before its sum over the
    components (with the same 1e-6 inside the log).
    """
    gaussian = distribution.distribution  # the torch Normal of the pre-squash action
    raw = th.atanh(action)
    return gaussian.log_prob(raw) - th.log(1 - action**2 + 1e-6)


def _project_onto_ball(change: np.ndarray, radius: float) -> np.ndarray:
    norm = np.linalg.norm(change, axis=1, keepdims=True)
    return change * np.minimum(radius / np.maximum(norm, 1e-12), 1.0).astype(change.dtype)


class MASActionEnv(VecEnvWrapper):
    """Executes the MAS-perturbed version of every action the learner sends, clipped to its bounds.

    ``executed_actions`` (as sent to the env) and ``executed_buffer_actions`` (the perturbed action,
    normalised, the form SB3 stores: unclipped unless ``clip_stored_actions``) hold the last step's
    actions for ``StoreExecutedAction``; ``None`` while the radius is 0 (the learner's actions are
    executed unchanged).

    :param venv: the learner's env
    :param adversary: the perturbation, built on the learner's policy
    :param radius: B, the L2 radius of the perturbation in the normalised action space
    :param clip_stored_actions: store the executed (clipped) action instead of the perturbed one
    """

    def __init__(
        self, venv: VecEnv, adversary: MASAdversary, radius: float, clip_stored_actions: bool = False
    ) -> None:
        super().__init__(venv)
        self.adversary = adversary
        self.radius = radius
        self.clip_stored_actions = clip_stored_actions
        self.executed_actions: np.ndarray | None = None
        self.executed_buffer_actions: np.ndarray | None = None
        self.n_perturbed = 0
        self.total_steps = 0
        self.total_change = 0.0
        self._observation: VecEnvObs | None = None

    def reset(self) -> VecEnvObs:
        self._observation = self.venv.reset()
        return self._observation

    def step_async(self, actions: np.ndarray) -> None:
        if self.radius > 0:
            if self._observation is None:
                raise RuntimeError(
                    "MASActionEnv: call reset() before step(): the perturbation needs the observation"
                )
            policy = self.adversary.policy
            sampled = policy.scale_action(actions)
            perturbed, steps = self.adversary.perturb(self._observation, sampled, self.radius)  # type: ignore[arg-type]  # SB3's VecEnvObs is wider than the observations its policies take (its evaluate_policy ignores the same)
            executed = np.clip(perturbed, -1.0, 1.0)
            actions = policy.unscale_action(executed)
            self.executed_actions = actions
            self.executed_buffer_actions = executed if self.clip_stored_actions else perturbed
            self.n_perturbed += len(steps)
            self.total_steps += int(steps.sum())
            self.total_change += float(np.linalg.norm(perturbed - sampled, axis=1).sum())
        self.venv.step_async(actions)

    def step_wait(self) -> VecEnvStepReturn:
        observation, rewards, dones, infos = self.venv.step_wait()
        self._observation = observation
        return observation, rewards, dones, infos


class StoreExecutedAction(BaseCallback):
    """Makes SB3 store the perturbed action (and later callbacks see the executed one), not the sampled one.

    SB3 calls the callbacks between ``env.step`` and storing the transition, with references to its
    ``actions`` and ``buffer_actions`` arrays in ``locals``: overwriting them in place is enough.
    A no-op while the learner's env is not a ``MASActionEnv``.
    """

    def _on_step(self) -> bool:
        env = self.training_env
        if isinstance(env, MASActionEnv) and env.executed_buffer_actions is not None:
            self.locals["buffer_actions"][...] = env.executed_buffer_actions
            self.locals["actions"][...] = env.executed_actions
        return True


class CAT(PlainSAC):
    """CAT with the MAS adversary: the protagonist learns alone, its executed actions perturbed.

    Per iteration the protagonist learns for ``episodes_per_agent`` episodes on the zero-force view
    (as in ``"sac"``), every action perturbed by ``MASAdversary`` within the radius of the
    iteration (``radius_at``). Logged per phase: ``cat/radius``, ``cat/mean_change`` (L2, in the
    normalised action space) and ``cat/mean_steps`` (gradient steps per action).

    :param radius: the final budget B*, an L2 radius in the normalised action space [-1, 1]^d;
        ``None``: the task's adversary force limit (``max_force``: cartpole 0.005, walker, hopper and
        cheetah 1.0), as the reference ``mas_experiment.py`` takes B* = ``new_adv_max_force``
    :param learning_rate: gradient-descent step size of the MAS adversary (paper 3)
    :param max_steps: most descent steps per action after the first two (paper and reference 25)
    :param tolerance: the MAS adversary stops once no component of the action moved by more than
        this in a step (paper 1e-3)
    :param curriculum: the fractions n / N of the iterations at which the radius leaves 0 and reaches
        B (paper 0.2 and 0.8)
    :param density: the density the MAS adversary descends: ``"reference"`` (the reference code's,
        the pre-squash Gaussian at the action) or ``"squashed"`` (the policy's own sampling density);
        see ``MASAdversary``
    :param clip_stored_actions: ``False`` (as the reference): the replay buffer stores the perturbed
        action as it is, up to B outside [-1, 1]; ``True``: clipped to [-1, 1], as executed (what
        this package did before 2026-12-24)
    """

    name = "cat"
    legacy_kwargs: ClassVar[dict[str, Any]] = {"density": "squashed", "clip_stored_actions": True}

    def __init__(
        self,
        radius: float | None = None,
        learning_rate: float = 3.0,
        max_steps: int = 25,
        tolerance: float = 1e-3,
        curriculum: tuple[float, float] = (0.2, 0.8),
        density: str = "reference",
        clip_stored_actions: bool = False,
    ) -> None:
        if radius is not None and not (is_number(radius) and 0 <= radius < math.inf):
            raise ValueError(
                f"radius must be None (the task's max_force) or a finite number >= 0, got {radius!r}"
            )
        if not (is_number(learning_rate) and 0 < learning_rate < math.inf):
            raise ValueError(f"learning_rate must be a finite number > 0, got {learning_rate!r}")
        max_steps = check_count("max_steps", max_steps)
        if not (is_number(tolerance) and 0 <= tolerance < math.inf):
            raise ValueError(f"tolerance must be a finite number >= 0, got {tolerance!r}")
        start, end = _pair(curriculum)
        if not 0 <= start <= end <= 1:
            raise ValueError(
                f"curriculum must be (start, end) with 0 <= start <= end <= 1, got {tuple(curriculum)!r}"
            )
        self.radius = None if radius is None else float(radius)  # numpy scalars too: the state is JSON
        self.learning_rate = float(learning_rate)
        self.max_steps = max_steps
        self.tolerance = float(tolerance)
        self.curriculum = (start, end)
        self.density = check_choice("density", density, DENSITIES)
        self.clip_stored_actions = check_bool("clip_stored_actions", clip_stored_actions)
        self._adversary: MASAdversary | None = None
        self._full_radius: float | None = self.radius

    def radius_at(self, iteration: int, n_iterations: int) -> float:
        """The radius of iteration ``iteration`` (1-based) of ``n_iterations`` N: the reference's table.

        ``mas_experiment.py`` gives its 0-based iteration i the entry i of: ``int(start N)`` zeros,
        ``linspace(0, B*, int(round(end - start, 2) N))``, then B* (for the paper's N = 200: 40
        zeros, 120 steps from 0 to B*, 40 times B*; at N = 10: 0, 0, 0, 0.2 B*, ..., B*, B*, B*).
        Iterations past the table (where the lengths round down) get B*.
        """
        assert self._full_radius is not None, "setup() resolves the default radius"
        start, end = self.curriculum
        index = iteration - 1
        warmup = int(start * n_iterations)
        ramp = int(round(end - start, 2) * n_iterations)
        if index < warmup:
            return 0.0
        if index < warmup + ramp:
            return float(np.linspace(0.0, self._full_radius, ramp)[index - warmup])
        return self._full_radius

    def setup(self, trainer: AdversarialTrainer) -> None:
        model = trainer.protagonist
        if not hasattr(model.policy, "actor") or not hasattr(model.policy.actor, "get_action_dist_params"):
            raise ValueError(
                "CAT's MAS adversary needs the protagonist's policy density: use a SAC-style model "
                f"(SAC, UACERSAC), got {type(model).__name__}"
            )
        if self.radius is None:
            self._full_radius = float(trainer.protagonist_view.shared_env.max_force)
        self._adversary = MASAdversary(
            model.policy, self.learning_rate, self.max_steps, self.tolerance, self.density
        )
        env = model.get_env()
        if isinstance(env, MASActionEnv):  # left on by a phase that was interrupted
            model.set_env(env.venv, force_reset=False)

    def callbacks(self, trainer: AdversarialTrainer, phase: Phase, iteration: int) -> list[BaseCallback]:
        return [StoreExecutedAction()]

    def on_phase_start(self, trainer: AdversarialTrainer, phase: Phase, iteration: int) -> None:
        assert self._adversary is not None, "setup() comes first"
        model = trainer.protagonist
        radius = self.radius_at(iteration, trainer.n_iterations)
        env = model.get_env()
        assert env is not None, "the trainer checked the protagonist's env"
        model.set_env(MASActionEnv(env, self._adversary, radius, self.clip_stored_actions), force_reset=False)

    def on_phase_end(
        self,
        trainer: AdversarialTrainer,
        phase: Phase,
        iteration: int,
        episode_returns: list[float],
        discounted_returns: list[float],
    ) -> None:
        model = trainer.protagonist
        env = model.get_env()
        assert isinstance(env, MASActionEnv), "on_phase_start() wrapped the protagonist's env"
        model.set_env(env.venv, force_reset=False)
        count = max(env.n_perturbed, 1)
        model.logger.record("cat/radius", env.radius)
        model.logger.record("cat/mean_change", env.total_change / count)
        model.logger.record("cat/mean_steps", env.total_steps / count)

    def state_dict(self) -> dict[str, Any]:
        return {
            "radius": self.radius,
            "learning_rate": self.learning_rate,
            "max_steps": self.max_steps,
            "tolerance": self.tolerance,
            "curriculum": list(self.curriculum),
            "density": self.density,
            "clip_stored_actions": self.clip_stored_actions,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.radius = self._full_radius = state["radius"]
        self.learning_rate = state["learning_rate"]
        self.max_steps = state["max_steps"]
        self.tolerance = state["tolerance"]
        start, end = state["curriculum"]
        self.curriculum = (start, end)
        self.density = check_choice("density", state.get("density", self.legacy_kwargs["density"]), DENSITIES)
        self.clip_stored_actions = state.get("clip_stored_actions", self.legacy_kwargs["clip_stored_actions"])


def _pair(curriculum: Any) -> tuple[float, float]:
    """``curriculum`` as a pair of numbers, with the error naming what was given."""
    try:
        start, end = curriculum
    except (TypeError, ValueError):
        raise ValueError(f"curriculum must be (start, end), got {curriculum!r}") from None
    if not (is_number(start) and is_number(end)):
        raise ValueError(f"curriculum must be (start, end) of numbers, got {curriculum!r}")
    return float(start), float(end)


METHODS[CAT.name] = CAT
