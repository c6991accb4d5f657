"""zoo_configs/uacer_sac.yml: plain YAML, the paper's values, and every entry builds a UACERSAC through the zoo."""

from __future__ import annotations

import argparse
import ast
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from gymnasium import spaces
from rl_zoo3.exp_manager import ExperimentManager

import sb3_uacer
from sb3_uacer import UACERSAC
from sb3_uacer.common.aggregation import make_aggregation
from sb3_uacer.zoo import ALGO_NAME, register

CONFIG = Path(__file__).parents[2] / "zoo_configs" / "uacer_sac.yml"
DM_CONTROL_OBS_DIMS = {
    "dm_control/cartpole-swingup_sparse-v0": 5,
    "dm_control/walker-run-v0": 24,
    "dm_control/hopper-hop-v0": 15,
    "dm_control/cheetah-run-v0": 17,
}
GYM_MUJOCO = ("InvertedPendulum-v5", "HalfCheetah-v5", "Hopper-v5", "Walker2d-v5")
PAPER_ENTRIES = (*DM_CONTROL_OBS_DIMS, *GYM_MUJOCO)
PAPER_POLICY_KWARGS = "dict(n_critics=5, diversity=True, net_arch=[256, 256, 256])"
PAPER_TDU = {"beta0": 0.85, "beta_min": 0.15, "decay": 3.0}
PAPER_VALUES = {
    "learning_rate": 1e-4,
    "qf_learning_rate": 3e-4,
    "ent_coef_learning_rate": 3e-4,
    "ent_coef": "auto_0.005",
    "target_entropy": "auto",
    "batch_size": 256,
    "buffer_size": 1_000_000,
    "learning_starts": 3000,
    "actor_learning_starts": 5000,
    "uniform_warmup": False,
    "gamma": 0.99,
    "tau": 0.005,
    "target_update_interval": 1,
    "aggregation": "tdu",
    "policy_kwargs": PAPER_POLICY_KWARGS,
}
# The keys whose string values the zoo's ExperimentManager passes to eval().
ZOO_EVALUATED_KEYS = (
    "policy_kwargs",
    "replay_buffer_class",
    "replay_buffer_kwargs",
    "monitor_kwargs",
    "normalize",
)


@pytest.fixture(scope="module")
def entries() -> dict[str, dict]:
    return yaml.safe_load(CONFIG.read_text())


def test_one_entry_per_task(entries: dict[str, dict]) -> None:
    assert set(entries) == {"Pendulum-v1", *PAPER_ENTRIES}


def test_pendulum_keeps_the_zoo_sac_settings(entries: dict[str, dict]) -> None:
    pendulum = entries["Pendulum-v1"]
    assert pendulum["n_timesteps"] == 20000 and pendulum["learning_rate"] == 1e-3
    assert pendulum["aggregation"] == "tdu" and pendulum["policy_kwargs"] == PAPER_POLICY_KWARGS
    for entry in entries.values():  # UACERSAC's defaults are the paper's; another aggregation takes none
        assert "aggregation_kwargs" not in entry


@pytest.mark.parametrize("env_id", PAPER_ENTRIES)
def test_paper_entries_state_the_paper_values(entries: dict[str, dict], env_id: str) -> None:
    entry = entries[env_id]
    assert {key: entry[key] for key in PAPER_VALUES} == PAPER_VALUES
    if env_id in DM_CONTROL_OBS_DIMS:
        assert entry["n_timesteps"] == 200 * 5 * 500
        assert (entry["train_freq"], entry["gradient_steps"]) == (3, 1)
        assert entry["env_kwargs"] == {"max_episode_steps": 500}
    else:
        assert (entry["train_freq"], entry["gradient_steps"]) == (1, 1)
        assert "env_kwargs" not in entry and "env_wrapper" not in entry


def test_policy_kwargs_is_the_only_string_the_zoo_evaluates(entries: dict[str, dict]) -> None:
    for env_id, entry in entries.items():
        evaluated = {key for key in ZOO_EVALUATED_KEYS if isinstance(entry.get(key), str)}
        assert evaluated == {"policy_kwargs"}, env_id


def test_sb3_uacer_calls_no_eval_or_exec() -> None:
    package = Path(sb3_uacer.__file__).parent
    calls = [
        f"{path.relative_to(package)}:{node.lineno}"
        for path in sorted(package.rglob("*.py"))
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in {"eval", "exec"}
    ]
    assert calls == []


def build_through_the_zoo(env_id: str, log_folder: Path) -> tuple[UACERSAC, ExperimentManager]:
    """The model the zoo's train would learn with: config read, preprocessed, env wrapped, model built."""
    register()
    manager = ExperimentManager(
        argparse.Namespace(),
        ALGO_NAME,
        env_id,
        str(log_folder),
        config=str(CONFIG),
        eval_freq=-1,
        seed=0,
        verbose=0,
    )
    setup = manager.setup_experiment()
    assert setup is not None
    model = setup[0]
    assert isinstance(model, UACERSAC)
    return model, manager


@pytest.mark.parametrize("env_id", ["Pendulum-v1", *PAPER_ENTRIES])
def test_every_entry_builds_the_configured_uacer_sac(
    entries: dict[str, dict], env_id: str, tmp_path: Path
) -> None:
    model, manager = build_through_the_zoo(env_id, tmp_path)
    entry = entries[env_id]
    assert manager.n_timesteps == entry["n_timesteps"]
    assert model.critic.n_critics == 5 and model.policy.diversity
    assert model.policy.net_arch == [256, 256, 256]
    assert model.aggregation == make_aggregation("tdu", **PAPER_TDU)
    learning_rates = (model.lr_schedule(1.0), model.qf_lr_schedule(1.0), model.ent_coef_lr_schedule(1.0))
    if env_id == "Pendulum-v1":
        assert learning_rates == pytest.approx((1e-3, 1e-3, 1e-3))
        return
    assert learning_rates == pytest.approx((1e-4, 3e-4, 3e-4))
    assert math.exp(model.log_ent_coef.item()) == pytest.approx(0.005)
    assert model.target_entropy == -np.prod(model.action_space.shape)
    assert (model.batch_size, model.buffer_size, model.gamma, model.tau) == (256, 1_000_000, 0.99, 0.005)
    assert (model.learning_starts, model.actor_learning_starts, model.uniform_warmup) == (3000, 5000, False)
    assert model.train_freq.frequency == entry["train_freq"] and model.gradient_steps == 1


@pytest.mark.parametrize("env_id", DM_CONTROL_OBS_DIMS)
def test_dm_control_entries_get_flat_float32_observations_and_500_steps(env_id: str, tmp_path: Path) -> None:
    model, _ = build_through_the_zoo(env_id, tmp_path)
    assert model.observation_space == spaces.Box(-np.inf, np.inf, (DM_CONTROL_OBS_DIMS[env_id],), np.float32)
    env = model.get_env()
    assert env is not None
    env.reset()
    actions = np.zeros((1, *model.action_space.shape), dtype=np.float32)
    dones = [bool(env.step(actions)[2][0]) for _ in range(500)]
    assert dones == [False] * 499 + [True]
    assert env.get_attr("spec")[0].max_episode_steps == 500
