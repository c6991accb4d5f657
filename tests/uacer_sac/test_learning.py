"""UACERSAC learns: a short Pendulum run must clearly beat a random policy.

Measured with this configuration (4000 steps, K = 3, 2 x 64, lr 1e-3, 5 deterministic episodes) by
``benchmarks/learning_threshold.py`` (``benchmarks/learning_threshold.md``, on the 2-core AMD EPYC):
seeds 0-4 reached -213 to -385 (seed 0: -213); a random policy scores -1333 on the same episodes. The threshold -700 leaves room
for platform noise but fails with broken gradients.
"""

import gymnasium as gym
import numpy as np
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_uacer import UACERSAC


def evaluate(policy, n_episodes: int = 5) -> float:
    env = gym.make("Pendulum-v1")
    env.reset(seed=100)
    mean, _ = evaluate_policy(policy, env, n_eval_episodes=n_episodes, deterministic=True, warn=False)
    return float(mean)


class RandomPolicy:
    def __init__(self) -> None:
        self.rng = np.random.default_rng(0)

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        return self.rng.uniform(-2, 2, size=(len(obs), 1)).astype(np.float32), None


def train(seed: int) -> UACERSAC:
    """The test's run (``benchmarks/learning_threshold.py`` runs it for more seeds)."""
    model = UACERSAC(
        "MlpPolicy",
        "Pendulum-v1",
        learning_rate=1e-3,
        learning_starts=200,
        seed=seed,
        policy_kwargs=dict(net_arch=[64, 64], n_critics=3),
    )
    return model.learn(4000)


def test_pendulum_beats_random_policy() -> None:
    random_return = evaluate(RandomPolicy())
    trained_return = evaluate(train(seed=0))
    assert random_return < -900
    assert trained_return > -700, f"trained {trained_return:.0f} vs random {random_return:.0f}"
