"""Final adversarial performance: the protagonist's return against a worst-case adversary.

The paper's Table IV (following QARL) freezes the final protagonist, trains a fresh SAC adversary
against it for M iterations of ``episodes_per_iteration`` episodes, then reports the protagonist's
mean return over 20 episodes against that adversary. One attacker for every method, so that the
rows of a table face the same adversary: by default (``default_adversary``) a plain SAC agent with
the paper's shared hyperparameters (``PAPER_ADVERSARY``); a QARL protagonist sees temperature 0, as
in the reference ``train_worst_adversary`` (``qarl_experiment.py`` of
AryamanReddi99/quantal-adversarial-rl), which is what a ``TemperatureEnv`` appends when nothing is
scheduled.

Where the defaults come from:

- M: neither paper gives it, and the reference's run configuration does not set it either: its
  ``AbstractExperiment`` defaults ``n_total_iterations_worst_adversary`` to 0 and ``src/main.py``
  never passes it, and with 0 its ``train_worst_adversary`` returns the run's own training
  adversary instead of training a fresh one. That is not the paper's protocol, so M stays a
  parameter; the command's default, 10, is this project's choice.
- Evaluation episodes sample from both policies (``deterministic=False``), as the reference's
  evaluation does (MushroomRL's ``Core.evaluate`` draws the SAC policies' actions, which sample);
  ``deterministic=True`` acts with the means instead.

``worst_case.json`` records the result with its protocol (``WorstCaseProtocol``), and the report
refuses to put results of different protocols in one table.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import TransformObservation
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_uacer.adversarial.callbacks import PhaseCallback
from sb3_uacer.common.checks import check_count
from sb3_uacer.common.registry import class_path
from sb3_uacer.common.seeding import seeded_global_rngs
from sb3_uacer.common.vec_normalize import normalized_observation
from sb3_uacer.envs import AdversarialEnv, AdversaryView, ProtagonistView
from sb3_uacer.uacer_sac import UACERSAC

Task = str | Callable[[], AdversarialEnv]
AdversaryFactory = Callable[[AdversaryView], OffPolicyAlgorithm]

PAPER_ADVERSARY: dict[str, Any] = {
    "learning_rate": 1e-4,
    "qf_learning_rate": 3e-4,
    "ent_coef_learning_rate": 3e-4,
    "ent_coef": "auto_0.005",
    "batch_size": 256,
    "buffer_size": 1_000_000,
    "tau": 0.005,
    "gamma": 0.99,
    "learning_starts": 3000,
    "actor_learning_starts": 5000,
    "uniform_warmup": False,
    "train_freq": 3,
    "aggregation": "min",
    "policy_kwargs": {"net_arch": [256, 256, 256], "n_critics": 2, "diversity": False},
}
"""The default worst-case attacker: SAC (``UACERSAC`` with two critics, the min target and no diversity)
with the paper's shared hyperparameters (3 x 256, actor lr 1e-4, critic and temperature lr 3e-4,
initial temperature 5e-3, batch 256) and the QARL code's start thresholds (updates from 3000
transitions, the actor from 5000, one gradient step per 3 env steps, acting with the policy from the
first step): the ``agent`` of ``zoo_configs/adversarial/sac.yml``."""

ADVERSARY_SEED_OFFSET = 20_000
"""The attacker's seed is the evaluation seed plus this (the run's own agents use seed and seed + 10000)."""


@dataclass(frozen=True)
class WorstCaseProtocol:
    """How a worst-case number was measured; results of different protocols are not comparable.

    :param attacker: the attacker's class (``module:qualname``)
    :param attacker_settings: its constructor arguments (JSON values)
    :param n_iterations: M, the attacker's training iterations
    :param episodes_per_iteration: its training episodes per iteration
    :param n_eval_episodes: the protagonist's evaluation episodes against it
    :param deterministic: whether the evaluation acted with the policies' means
    :param seed: the evaluation seed (the attacker's is ``seed + ADVERSARY_SEED_OFFSET``)
    """

    attacker: str
    attacker_settings: dict[str, Any]
    n_iterations: int
    episodes_per_iteration: int
    n_eval_episodes: int
    deterministic: bool
    seed: int | None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class EvaluationResult:
    """Undiscounted protagonist returns over ``n_episodes`` episodes, and how they were measured."""

    mean_return: float
    std_return: float
    n_episodes: int
    protocol: WorstCaseProtocol | None = field(default=None, compare=False)

    def to_dict(self) -> dict[str, Any]:
        result: dict[str, Any] = {
            "mean_return": self.mean_return,
            "std_return": self.std_return,
            "n_episodes": self.n_episodes,
        }
        if self.protocol is not None:
            result["protocol"] = self.protocol.to_dict()
        return result


def default_adversary(env: AdversaryView, seed: int | None = None, device: str = "auto") -> UACERSAC:
    """A fresh plain SAC attacker with ``PAPER_ADVERSARY``'s settings (a copy: SB3 writes into policy_kwargs)."""
    return UACERSAC("MlpPolicy", env, seed=seed, device=device, **copy.deepcopy(PAPER_ADVERSARY))


def evaluate_against(
    protagonist: OffPolicyAlgorithm,
    task: Task,
    adversary: OffPolicyAlgorithm | None = None,
    n_episodes: int = 20,
    deterministic: bool = True,
    seed: int | None = 0,
    **task_overrides: Any,
) -> EvaluationResult:
    """The protagonist's return against ``adversary`` (``None``: no force) on a fresh view of ``task``.

    ``deterministic`` applies to both: the protagonist and the adversary act with their means, or sample.
    ``seed`` seeds the episodes' resets and the global RNGs the sampled actions draw from (restored
    afterwards, so the result does not depend on what the caller drew before); ``None``: unseeded.
    A model trained under SB3's ``VecNormalize`` acts on observations normalised with its statistics.
    """
    with seeded_global_rngs(seed, protagonist.device):
        return _returns_against(
            protagonist, task, adversary, n_episodes, deterministic, seed, **task_overrides
        )


def _returns_against(
    protagonist: OffPolicyAlgorithm,
    task: Task,
    adversary: OffPolicyAlgorithm | None,
    n_episodes: int,
    deterministic: bool,
    seed: int | None,
    **task_overrides: Any,
) -> EvaluationResult:
    """``evaluate_against``'s episodes, drawing from the global RNGs as they are."""
    n_episodes = check_count("n_episodes", n_episodes)
    view = ProtagonistView(task, opponent=adversary, deterministic=deterministic, **task_overrides)
    env: gym.Env = Monitor(view)
    if env.observation_space != protagonist.observation_space:
        raise ValueError(
            f"the protagonist observes {protagonist.observation_space}, the task {env.observation_space}"
        )
    if protagonist.get_vec_normalize_env() is not None:
        env = TransformObservation(
            env, lambda observation: normalized_observation(protagonist, observation), env.observation_space
        )
    env.reset(seed=seed)
    returns, _ = evaluate_policy(
        protagonist, env, n_eval_episodes=n_episodes, deterministic=deterministic, return_episode_rewards=True
    )
    return EvaluationResult(float(np.mean(returns)), float(np.std(returns)), n_episodes)


def train_worst_case_adversary(
    protagonist: OffPolicyAlgorithm,
    task: Task,
    n_iterations: int,
    episodes_per_iteration: int = 5,
    make_adversary: AdversaryFactory | None = None,
    deterministic_protagonist: bool = False,
    seed: int | None = None,
    **task_overrides: Any,
) -> OffPolicyAlgorithm:
    """Train a fresh adversary against the frozen ``protagonist`` for ``n_iterations`` x episodes.

    The protagonist is only asked for actions (sampled, unless ``deterministic_protagonist``): its
    parameters, buffer and counters are untouched. ``make_adversary=None``: ``default_adversary``.
    ``seed`` seeds the default attacker, or one that ``make_adversary`` built without a seed (SB3's
    ``set_random_seed``: the global RNGs, its action space and its env).
    """
    n_iterations = check_count("n_iterations (M)", n_iterations)
    episodes_per_iteration = check_count("episodes_per_iteration", episodes_per_iteration)
    env = AdversaryView(task, opponent=protagonist, deterministic=deterministic_protagonist, **task_overrides)
    adversary = make_adversary(env) if make_adversary is not None else default_adversary(env, seed)
    if seed is not None and adversary.seed is None:
        adversary.set_random_seed(seed)
    n_episodes = n_iterations * episodes_per_iteration
    adversary.learn(
        total_timesteps=n_episodes * env.shared_env.horizon + 1,
        callback=PhaseCallback(n_episodes, progress=None),
        log_interval=None,  # type: ignore[arg-type]  # SB3 annotates int, but its collect_rollouts takes None: no log dumps
    )
    return adversary


def worst_case_evaluation(
    protagonist: OffPolicyAlgorithm,
    task: Task,
    n_iterations: int,
    episodes_per_iteration: int = 5,
    n_eval_episodes: int = 20,
    make_adversary: AdversaryFactory | None = None,
    seed: int | None = 0,
    deterministic: bool = False,
    device: str = "auto",
    attacker: tuple[str, dict[str, Any]] | None = None,
    **task_overrides: Any,
) -> tuple[EvaluationResult, OffPolicyAlgorithm]:
    """Train a worst-case adversary (M = ``n_iterations``), then evaluate the protagonist against it.

    :param make_adversary: the attacker's factory; ``None``: ``default_adversary`` (seeded with
        ``seed + ADVERSARY_SEED_OFFSET``, on ``device``)
    :param seed: seeds the evaluation episodes' resets and, with ``seed + ADVERSARY_SEED_OFFSET``, the
        global RNGs for the attacker's training and the evaluation (as SB3 seeds the default attacker,
        so that one given by ``make_adversary`` without a seed is reproducible too); the caller's RNGs
        are restored afterwards. ``None``: unseeded
    :param deterministic: evaluate with both policies' means; default: sample, as the reference
    :param attacker: ``(class path, settings)`` of a ``make_adversary`` attacker, for the recorded
        protocol; ``None``: the default attacker's, or the class of what ``make_adversary`` made
    :returns: the result (with its ``WorstCaseProtocol``) and the trained attacker
    """
    n_iterations = check_count("n_iterations (M)", n_iterations)  # stored in the protocol (JSON): Python ints
    episodes_per_iteration = check_count("episodes_per_iteration", episodes_per_iteration)
    n_eval_episodes = check_count("n_eval_episodes", n_eval_episodes)
    adversary_seed = None if seed is None else seed + ADVERSARY_SEED_OFFSET
    if make_adversary is None:

        def make_adversary(env: AdversaryView) -> OffPolicyAlgorithm:
            return default_adversary(env, adversary_seed, device)

        attacker = attacker or (class_path(UACERSAC), PAPER_ADVERSARY)
    with seeded_global_rngs(adversary_seed, protagonist.device):
        adversary = train_worst_case_adversary(
            protagonist,
            task,
            n_iterations,
            episodes_per_iteration,
            make_adversary=make_adversary,
            seed=adversary_seed,
            **task_overrides,
        )
        result = _returns_against(
            protagonist, task, adversary, n_eval_episodes, deterministic, seed, **task_overrides
        )
    name, settings = attacker or (class_path(adversary), {})
    protocol = WorstCaseProtocol(
        name,
        copy.deepcopy(settings),
        n_iterations,
        episodes_per_iteration,
        n_eval_episodes,
        deterministic,
        seed,
    )
    return EvaluationResult(result.mean_return, result.std_return, result.n_episodes, protocol), adversary
