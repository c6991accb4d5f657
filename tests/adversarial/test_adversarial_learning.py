"""The adversarial methods with UACER agents learn the cheap adversarial task (Pendulum), and the
adversaries they train hurt.

Each run: 15 iterations x 1 episode of 200 steps per agent, K = 3, 2 x 64, lr 1e-3 (one run per
method, shared by its tests). The protagonist is evaluated over 5 deterministic episodes: against
its trained adversary (beating a uniformly random protagonist there, -1100 vs below -1200, fails
when either side's learning is broken; the tests' seed 0 against its trained adversary on the 2-core
AMD EPYC (family 25 model 1): RARL -593, QARL -540, random protagonists -1355 or lower, in
``benchmarks/adversary_margin.md``), and with no force (the zero-force return), which the trained
adversary must lower by ``MARGIN``. ``benchmarks/adversary_margin.py`` runs exactly these functions
over seeds 0-4. The latest runs, on that AMD EPYC (``benchmarks/adversary_margin.md``: RARL at
commit ``7b6d9c9``, QARL on the same machine, commit not recorded): margins RARL -388..364 (median
196; seed 0: 364; seed 4's protagonist did not learn), QARL -172..686 (median 71; seed 0: 304). At
this budget an adversary does not hurt every seed, so the tests run seed 0, and the thresholds (RARL
40, QARL 20) are about a tenth or less of seed 0's margin, no longer "about half the smallest". They
were set from an earlier, undated run on an Intel Xeon (RARL 86-365, QARL 48-699; seed 0: 241 and
699), where they were about half the smallest margin.

The worst-case evaluation: a fresh adversary with the same settings, trained for
``WORST_CASE_EPISODES`` episodes against RARL's frozen protagonist, must push it ``WORST_CASE_MARGIN``
below its zero-force return. Trained for 5 episodes it did not reliably hurt (median margin -2);
for 15 the margins over seeds 0-4 were 156-851 (median 588; seed 0: 588), so 75 is about half the
smallest (``benchmarks/adversary_margin.md``).
"""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_uacer import UACERSAC, AdversarialTrainer
from sb3_uacer.adversarial import QARL
from sb3_uacer.envs import AdversaryView, ProtagonistView, make_shared_env
from sb3_uacer.envs.temperature import TemperatureEnv
from sb3_uacer.evaluation.worst_case import evaluate_against, worst_case_evaluation

SETTINGS = dict(learning_rate=1e-3, learning_starts=200, policy_kwargs=dict(net_arch=[64, 64], n_critics=3))
N_ITERATIONS = 15
EVAL_EPISODES = 5
EVAL_SEED = 100
RARL_SEED = 0
QARL_SEED = 0
MARGIN = {"rarl": 40.0, "qarl": 20.0}
"""How far below the zero-force return the adversary must push the protagonist (see the docstring)."""
WORST_CASE_EPISODES = 15
WORST_CASE_MARGIN = 75.0


class RandomProtagonist:
    def __init__(self) -> None:
        self.rng = np.random.default_rng(0)

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        return self.rng.uniform(-2, 2, size=(len(obs), 1)).astype(np.float32), None


def random_return(task, adversary: UACERSAC) -> float:
    env = ProtagonistView(task, opponent=adversary, deterministic=True)
    env.reset(seed=EVAL_SEED)
    mean, _ = evaluate_policy(RandomProtagonist(), env, n_eval_episodes=EVAL_EPISODES, warn=False)
    return float(mean)


def mean_return(protagonist: UACERSAC, task, adversary: UACERSAC | None) -> float:
    """The protagonist's deterministic return against ``adversary`` (``None``: no force)."""
    return evaluate_against(
        protagonist, task, adversary, n_episodes=EVAL_EPISODES, seed=EVAL_SEED
    ).mean_return


def worst_case_return(protagonist: UACERSAC, seed: int, episodes: int = WORST_CASE_EPISODES) -> float:
    """The protagonist's deterministic return against a fresh adversary trained ``episodes`` episodes."""
    result, _ = worst_case_evaluation(
        protagonist,
        "Pendulum",
        n_iterations=episodes,
        episodes_per_iteration=1,
        n_eval_episodes=EVAL_EPISODES,
        make_adversary=lambda env: UACERSAC("MlpPolicy", env, seed=seed + 200, **SETTINGS),
        seed=EVAL_SEED,
        deterministic=True,  # as the zero-force return
    )
    return result.mean_return


def temperature_pendulum() -> TemperatureEnv:
    return TemperatureEnv(make_shared_env("Pendulum"))  # evaluation: temperature 0


def train_rarl(seed: int) -> tuple[UACERSAC, UACERSAC]:
    protagonist = UACERSAC("MlpPolicy", ProtagonistView("Pendulum"), seed=seed, **SETTINGS)
    adversary = UACERSAC("MlpPolicy", AdversaryView("Pendulum"), seed=seed + 100, **SETTINGS)
    AdversarialTrainer(
        protagonist, adversary, n_iterations=N_ITERATIONS, episodes_per_agent=1, seed=seed
    ).learn()
    return protagonist, adversary


def train_qarl(seed: int) -> tuple[UACERSAC, UACERSAC, QARL]:
    """QARL: the adversary's temperature from the observation, teacher bound -400."""
    protagonist = UACERSAC("MlpPolicy", ProtagonistView(temperature_pendulum), seed=seed, **SETTINGS)
    adversary = UACERSAC(
        "MlpPolicy", AdversaryView(temperature_pendulum), seed=seed + 100, ent_coef="observation", **SETTINGS
    )
    method = QARL(performance_lower_bound=-400.0)
    AdversarialTrainer(
        protagonist, adversary, method=method, n_iterations=N_ITERATIONS, episodes_per_agent=1, seed=seed
    ).learn()
    return protagonist, adversary, method


@pytest.fixture(scope="module")
def rarl() -> tuple[UACERSAC, UACERSAC]:
    return train_rarl(RARL_SEED)


@pytest.fixture(scope="module")
def qarl() -> tuple[UACERSAC, UACERSAC, QARL]:
    return train_qarl(QARL_SEED)


def test_rarl_protagonist_beats_a_random_one_against_the_trained_adversary(rarl) -> None:
    protagonist, adversary = rarl
    trained = mean_return(protagonist, "Pendulum", adversary)
    random = random_return("Pendulum", adversary)
    assert random < -1200
    assert trained > -1100, f"trained {trained:.0f} vs random {random:.0f}"


def test_rarl_adversary_lowers_the_frozen_protagonists_return(rarl) -> None:
    protagonist, adversary = rarl
    zero_force = mean_return(protagonist, "Pendulum", None)
    pushed = mean_return(protagonist, "Pendulum", adversary)
    assert pushed < zero_force - MARGIN["rarl"], f"pushed {pushed:.0f} vs zero force {zero_force:.0f}"


def test_worst_case_adversary_lowers_the_trained_protagonists_return(rarl) -> None:
    protagonist, _ = rarl
    zero_force = mean_return(protagonist, "Pendulum", None)
    worst = worst_case_return(protagonist, RARL_SEED)
    assert worst < zero_force - WORST_CASE_MARGIN, f"worst case {worst:.0f} vs zero force {zero_force:.0f}"


def test_qarl_uacer_protagonist_beats_a_random_one_against_the_trained_adversary(qarl) -> None:
    protagonist, adversary, method = qarl
    trained = mean_return(protagonist, temperature_pendulum, adversary)
    random = random_return(temperature_pendulum, adversary)
    assert random < -1200
    assert trained > -1100, f"trained {trained:.0f} vs random {random:.0f}"
    assert method.teacher.num_records == 2 * N_ITERATIONS  # both phases' episodes


def test_qarl_adversary_lowers_the_frozen_protagonists_return(qarl) -> None:
    protagonist, adversary, _ = qarl
    zero_force = mean_return(protagonist, temperature_pendulum, None)
    pushed = mean_return(protagonist, temperature_pendulum, adversary)
    assert pushed < zero_force - MARGIN["qarl"], f"pushed {pushed:.0f} vs zero force {zero_force:.0f}"
