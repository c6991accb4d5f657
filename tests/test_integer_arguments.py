"""Integer arguments take numpy integers (stored as Python ints) and refuse bools."""

import json

import numpy as np
import pytest

from sb3_uacer import UACERSAC, AdversarialTrainer
from sb3_uacer.common.checks import is_integer
from sb3_uacer.envs import AdversaryView, ProtagonistView
from sb3_uacer.evaluation import RobustnessEvalCallback

TINY = dict(learning_starts=30, batch_size=16, policy_kwargs=dict(net_arch=[16], n_critics=2))


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (3, True),
        (np.int64(3), True),
        (np.int32(3), True),
        (True, False),
        (np.bool_(True), False),
        (3.0, False),
        ("3", False),
    ],
)
def test_is_integer(value: object, expected: bool) -> None:
    assert is_integer(value) is expected


def test_n_critics_takes_a_numpy_integer() -> None:
    model = UACERSAC("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[8], n_critics=np.int64(3)))
    assert model.critic.n_critics == 3
    assert type(model.critic.n_critics) is int


def test_trainer_takes_numpy_integers_and_saves(tmp_path) -> None:
    protagonist = UACERSAC("MlpPolicy", ProtagonistView("Pendulum", horizon=40), seed=0, **TINY)
    adversary = UACERSAC("MlpPolicy", AdversaryView("Pendulum", horizon=40), seed=1, **TINY)
    trainer = AdversarialTrainer(
        protagonist, adversary, n_iterations=np.int64(1), episodes_per_agent=np.int64(1), seed=0
    )
    assert type(trainer.n_iterations) is int and type(trainer.episodes_per_agent) is int
    trainer.learn()
    folder = trainer.save(tmp_path / "ckpt")  # trainer.json: json.dumps refuses numpy integers
    assert json.loads((folder / "trainer.json").read_text())["n_iterations"] == 1
    trainer.close()


def test_horizon_refuses_a_bool() -> None:
    with pytest.raises(ValueError, match="Pendulum: horizon must be an integer >= 1, got True"):
        ProtagonistView("Pendulum", horizon=True)


@pytest.mark.parametrize("name", ["n_eval_episodes", "eval_freq", "every_iterations", "n_envs"])
def test_robustness_callback_refuses_a_bool(name: str) -> None:
    with pytest.raises(ValueError, match=f"{name} must be an integer >= 1, got True"):
        RobustnessEvalCallback("Pendulum", **{name: True})
