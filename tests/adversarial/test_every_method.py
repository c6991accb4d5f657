"""Every method with SB3 SAC agents and with UACERSAC agents, through one trainer and one switch (``algo``).

Each combination trains 3 iterations straight, and 2 iterations + checkpoint + load + 1 iteration: the
two must end bit for bit equal (parameters and whole replay buffers), on the cheap adversarial task.
"""

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC

from sb3_uacer import UACERSAC, AdversarialTrainer, experiment
from sb3_uacer.adversarial import METHODS, CheckpointEveryIterations, IterationCallback

AGENT = {"learning_starts": 15, "batch_size": 8, "policy_kwargs": {"net_arch": [8]}}
METHOD_KWARGS: dict[str, dict[str, Any]] = {"qarl": {"performance_lower_bound": -1e9}, "cat": {"radius": 0.3}}


def config(method: str, algo: str) -> dict[str, Any]:
    adversary = {**AGENT, "ent_coef": "observation"} if method == "qarl" else AGENT
    return {
        "method": method,
        "method_kwargs": METHOD_KWARGS.get(method, {}),
        "algo": algo,
        "n_iterations": 3,
        "episodes_per_agent": 1,
        "adversary_first": True,
        "env_kwargs": {"horizon": 20},
        "protagonist": AGENT,
        "adversary": adversary,
        "source": "test",
    }


class StopAfterTwo(IterationCallback):
    def on_iteration_end(self, trainer: AdversarialTrainer, iteration: int) -> bool:
        return iteration < 2


def assert_same(a: AdversarialTrainer, b: AdversarialTrainer) -> None:
    assert a.iteration == b.iteration == 3
    for agent, model in a.models.items():
        other = b.models[agent]
        assert model.num_timesteps == other.num_timesteps
        for p, q in zip(model.policy.state_dict().values(), other.policy.state_dict().values(), strict=True):
            assert th.equal(p, q), agent
        buffer, other_buffer = model.replay_buffer, other.replay_buffer
        assert (buffer.pos, buffer.full) == (other_buffer.pos, other_buffer.full)
        for field in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
            np.testing.assert_array_equal(getattr(buffer, field), getattr(other_buffer, field), err_msg=field)


def test_every_method_is_covered() -> None:
    assert set(METHODS) == {"sac", "rarl", "qarl", "mixedne-ld", "cat"}


@pytest.mark.parametrize("algo", ["sac", "uacer_sac"])
@pytest.mark.parametrize("method", ["sac", "rarl", "qarl", "mixedne-ld", "cat"])
def test_each_method_trains_saves_loads_and_resumes_exactly(method: str, algo: str, tmp_path: Path) -> None:
    settings = config(method, algo)
    straight = experiment.build_trainer(settings, "Pendulum", seed=4, device="cpu")
    straight.learn()
    expected = UACERSAC if algo == "uacer_sac" else SAC
    assert all(type(model) is expected for model in straight.models.values())
    assert (straight.adversary is None) == (not METHODS[method].needs_adversary)

    callbacks = [CheckpointEveryIterations(str(tmp_path)), StopAfterTwo()]
    first = experiment.build_trainer(settings, "Pendulum", seed=4, device="cpu", callbacks=callbacks)
    first.learn()
    assert first.iteration == 2
    resumed = AdversarialTrainer.load(tmp_path, env=experiment.task_env("Pendulum", settings), device="cpu")
    assert type(resumed.method) is type(straight.method) and resumed.n_iterations == 3
    resumed.learn()
    assert_same(straight, resumed)
