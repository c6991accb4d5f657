"""Every study file shipped in the repository is valid and expands to the runs it describes."""

from pathlib import Path

import pytest

from sb3_uacer import experiment
from sb3_uacer.sweep import load_study

STUDIES = {
    "zoo_configs/adversarial/study.yml": (3, {"Pendulum"}, 2),
    "benchmarks/study_small.yml": (6, {"Pendulum", "CartpoleSwingup"}, 3),
    "benchmarks/study_paper.yml": (19, {"CartpoleSwingupSparse", "WalkerRun", "HopperHop", "CheetahRun"}, 5),
    "benchmarks/study_paper_k.yml": (1, {"WalkerRun", "HopperHop"}, 5),
    "benchmarks/study_precision_fp32.yml": (1, {"Pendulum"}, 3),
    "benchmarks/study_precision_bf16.yml": (1, {"Pendulum"}, 3),
}
VARIANTS = {"benchmarks/study_paper_k.yml": 9}


@pytest.mark.parametrize("path", list(STUDIES))
def test_each_study_file_expands_to_configs_x_tasks_x_seeds(path: str) -> None:
    n_configs, tasks, n_seeds = STUDIES[path]
    study = load_study(path)
    assert len(study.runs) == n_configs * VARIANTS.get(path, 1) * len(tasks) * n_seeds
    assert {run.task for run in study.runs} == tasks
    assert len({run.config for run in study.runs}) == n_configs
    assert len({run.folder for run in study.runs}) == len(study.runs)


def test_the_paper_study_runs_at_the_paper_budget() -> None:
    study = load_study("benchmarks/study_paper.yml")
    assert {run.n_iterations for run in study.runs} == {200}
    expected = (
        "protagonist.precision:bf16",
        "adversary.precision:bf16",
        "evaluation.protocol:reference",
        "evaluation.episode_seeds:per_sweep",
        "evaluation.n_envs:11",
        "checkpoint_every:5",
        "log_formats:[csv]",
    )
    assert all(tuple(run.params) == expected for run in study.runs)  # the only changes of the configs
    methods = {Path(run.config).stem for run in study.runs}
    for method in ("sac", "rarl", "qarl", "mixedne_ld", "cat"):
        assert {method, f"{method}_uacer"} <= methods


@pytest.mark.parametrize("path", ["benchmarks/study_paper.yml", "benchmarks/study_paper_k.yml"])
def test_the_paper_studies_sweep_with_the_reference_protocol_a_row_at_a_time_and_checkpoint_after_it(
    path: str,
) -> None:
    run = load_study(path).runs[0]
    config = experiment.load_config(run.config, run.task, list(run.params))
    assert config["evaluation"]["protocol"] == "reference" and config["evaluation"]["n_envs"] == 11
    assert config["evaluation"]["episode_seeds"] == "per_sweep"
    assert config["checkpoint_every"] == config["evaluation"]["every_iterations"] == 5


def test_the_k_study_is_qarl_uacer_once_per_k() -> None:
    study = load_study("benchmarks/study_paper_k.yml")
    labels = {run.folder.parent.name for run in study.runs}
    assert labels == {f"qarl_uacer_k{k}" for k in range(2, 11)}
    for run in study.runs:
        if run.seed == 0 and run.task == "HopperHop":
            config = experiment.load_config(run.config, run.task, list(run.params))
            k = int(config["label"].removeprefix("qarl_uacer_k"))
            assert config["family"] == "qarl_uacer_K" and config["n_iterations"] == 200
            for agent in ("protagonist", "adversary"):
                assert config[agent]["policy_kwargs"] == {
                    "net_arch": [256, 256, 256],
                    "n_critics": k,
                    "diversity": True,
                }
                assert config[agent]["aggregation"] == "tdu" and config[agent]["precision"] == "bf16"
            assert config["adversary"]["ent_coef"] == "observation"
