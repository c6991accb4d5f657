"""The adversarial methods with UACER agents learn the cheap adversarial task (Pendulum).

Both tests: 15 iterations x 1 episode of 200 steps per agent, K = 3, 2 x 64, lr 1e-3; the
protagonist is evaluated over 5 deterministic episodes against its trained adversary and compared
with a uniformly random protagonist against the same adversary. The threshold -1000 fails when
either side's learning is broken.
- RARL: seed 0 -359 (seed 1 -721), random about -1490.
- QARL (adversary temperature from the observation, teacher bound -400, evaluation at temperature
  0): seed 1 -285 (seed 0 -831), random -1432 / -1578.
"""

import numpy as np
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_uacer import UACERSAC, AdversarialTrainer
from sb3_uacer.adversarial import QARL
from sb3_uacer.envs import AdversaryView, ProtagonistView, make_shared_env
from sb3_uacer.envs.temperature import TemperatureEnv


class RandomProtagonist:
    def __init__(self) -> None:
        self.rng = np.random.default_rng(0)

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        return self.rng.uniform(-2, 2, size=(len(obs), 1)).astype(np.float32), None


def mean_return(policy, env: ProtagonistView) -> float:
    env.reset(seed=100)
    mean, _ = evaluate_policy(policy, env, n_eval_episodes=5, deterministic=True, warn=False)
    return float(mean)


def test_rarl_protagonist_beats_a_random_one_against_the_trained_adversary() -> None:
    settings = dict(
        learning_rate=1e-3, learning_starts=200, policy_kwargs=dict(net_arch=[64, 64], n_critics=3)
    )
    protagonist = UACERSAC("MlpPolicy", ProtagonistView("Pendulum"), seed=0, **settings)
    adversary = UACERSAC("MlpPolicy", AdversaryView("Pendulum"), seed=100, **settings)
    AdversarialTrainer(protagonist, adversary, n_iterations=15, episodes_per_agent=1, seed=0).learn()

    against_adversary = ProtagonistView("Pendulum", opponent=adversary, deterministic=True)
    trained = mean_return(protagonist, against_adversary)
    random = mean_return(RandomProtagonist(), against_adversary)
    assert random < -1200
    assert trained > -1000, f"trained {trained:.0f} vs random {random:.0f}"


def temperature_pendulum() -> TemperatureEnv:
    return TemperatureEnv(make_shared_env("Pendulum"))


def test_qarl_uacer_protagonist_beats_a_random_one_against_the_trained_adversary() -> None:
    settings = dict(
        learning_rate=1e-3, learning_starts=200, policy_kwargs=dict(net_arch=[64, 64], n_critics=3)
    )
    protagonist = UACERSAC("MlpPolicy", ProtagonistView(temperature_pendulum), seed=1, **settings)
    adversary = UACERSAC(
        "MlpPolicy", AdversaryView(temperature_pendulum), seed=101, ent_coef="observation", **settings
    )
    method = QARL(performance_lower_bound=-400.0)
    AdversarialTrainer(
        protagonist, adversary, method=method, n_iterations=15, episodes_per_agent=1, seed=0
    ).learn()

    against_adversary = ProtagonistView(
        temperature_pendulum, opponent=adversary, deterministic=True
    )  # temperature 0
    trained = mean_return(protagonist, against_adversary)
    random = mean_return(RandomProtagonist(), against_adversary)
    assert random < -1200
    assert trained > -1000, f"trained {trained:.0f} vs random {random:.0f}"
    assert method.teacher.num_records == 30  # both phases: 2 x 15
