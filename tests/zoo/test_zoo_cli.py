"""``python -m sb3_uacer.zoo``: the zoo's own train, enjoy and -optimize runs with ``uacer_sac``."""

from __future__ import annotations

import argparse
import pickle
import runpy
import sys
from pathlib import Path

import numpy as np
import optuna
import pytest
import rl_zoo3
import yaml
from stable_baselines3 import SAC

from sb3_uacer import UACERSAC
from sb3_uacer.common.aggregation import make_aggregation
from sb3_uacer.zoo import convert_uacer_sac_params
from sb3_uacer.zoo.__main__ import _zoo_options, main

CONFIG = str(Path(__file__).parents[2] / "zoo_configs" / "uacer_sac.yml")
PAPER_TDU = make_aggregation("tdu", beta0=0.85, beta_min=0.15, decay=3.0)


def train(log_folder: Path, *options: str, algo: str = "uacer_sac") -> None:
    """One zoo training run on Pendulum-v1 into ``log_folder``, seeded, quiet, short episodes."""
    main(
        [
            "train",
            *("--algo", algo, "--env", "Pendulum-v1", "-f", str(log_folder), "--seed", "7"),
            *("--verbose", "0", "--env-kwargs", "max_episode_steps:50"),
            *options,
        ]
    )


@pytest.fixture(scope="module")
def config_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run with the config's network and aggregation; only the budget and batch are shrunk."""
    logs = tmp_path_factory.mktemp("zoo_logs")
    train(
        logs,
        *("-conf", CONFIG, "-n", "300", "-params", "learning_starts:280", "batch_size:16"),
        *("--eval-freq", "150", "--eval-episodes", "1", "--save-freq", "150", "-tb", str(logs / "tb")),
    )
    return logs


def test_train_keeps_the_zoo_run_layout(config_run: Path) -> None:
    run = config_run / "uacer_sac" / "Pendulum-v1_1"
    assert (run / "Pendulum-v1.zip").is_file()
    assert (run / "best_model.zip").is_file()
    assert (run / "0.monitor.csv").is_file()
    assert (run / "rl_model_150_steps.zip").is_file() and (run / "rl_model_300_steps.zip").is_file()
    assert list((config_run / "tb" / "Pendulum-v1" / "UACERSAC_1").glob("events.out.tfevents.*"))
    params = run / "Pendulum-v1"
    config = yaml.load((params / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    args = yaml.load((params / "args.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert config["aggregation"] == "tdu" and config["learning_starts"] == 280
    assert config["policy_kwargs"] == "dict(n_critics=5, diversity=True, net_arch=[256, 256, 256])"
    assert args["algo"] == "uacer_sac" and args["seed"] == 7 and args["conf_file"] == CONFIG
    evaluations = np.load(run / "evaluations.npz")
    np.testing.assert_array_equal(evaluations["timesteps"], [150, 300])
    np.testing.assert_array_equal(evaluations["ep_lengths"], [[50], [50]])


def test_saved_model_has_the_config_ensemble_and_aggregation(config_run: Path) -> None:
    model = UACERSAC.load(config_run / "uacer_sac" / "Pendulum-v1_1" / "Pendulum-v1.zip")
    assert model.num_timesteps == 300 and model._n_updates == 20
    assert model.critic.n_critics == 5 and model.policy.net_arch == [256, 256, 256]
    assert model.policy.diversity
    assert model.aggregation == PAPER_TDU
    assert model.lr_schedule(1.0) == pytest.approx(1e-3) and model.qf_lr_schedule(1.0) == pytest.approx(1e-3)


def test_enjoy_runs_the_trained_model(config_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    main(
        [
            "enjoy",
            *("--algo", "uacer_sac", "--env", "Pendulum-v1", "-f", str(config_run), "--exp-id", "1"),
            *("--no-render", "-n", "50", "--env-kwargs", "max_episode_steps:25"),
        ]
    )
    out = capsys.readouterr().out
    assert str(config_run / "uacer_sac" / "Pendulum-v1_1" / "Pendulum-v1.zip") in out
    assert "2 Episodes" in out and "Mean episode length: 25.00" in out


def test_trained_agent_continues_training(config_run: Path, tmp_path: Path) -> None:
    trained = config_run / "uacer_sac" / "Pendulum-v1_1" / "Pendulum-v1.zip"
    options = [
        "-conf",
        CONFIG,
        "-i",
        str(trained),
        "-n",
        "20",
        "--eval-freq",
        "-1",
        "-params",
        "learning_starts:5",
    ]
    train(tmp_path, *options)
    model = UACERSAC.load(tmp_path / "uacer_sac" / "Pendulum-v1_1" / "Pendulum-v1.zip")
    assert model.aggregation == PAPER_TDU and model._n_updates > 20


def test_params_override_reaches_the_model(tmp_path: Path) -> None:
    train(
        tmp_path,
        *("-conf", CONFIG, "-n", "120", "--eval-freq", "-1", "-params", "learning_starts:100"),
        'policy_kwargs:"dict(n_critics=3, diversity=False, net_arch=[16])"',
        "aggregation:'min'",  # the config's TDU has no aggregation_kwargs to clear
    )
    model = UACERSAC.load(tmp_path / "uacer_sac" / "Pendulum-v1_1" / "Pendulum-v1.zip")
    assert model.critic.n_critics == 3 and model.policy.net_arch == [16] and not model.policy.diversity
    assert model.aggregation == make_aggregation("min")
    assert model.learning_starts == 100 and model._n_updates == 20


def test_optimize_runs_trials_whose_models_get_the_sampled_kwargs(tmp_path: Path) -> None:
    train(
        tmp_path,
        *("-conf", CONFIG, "-n", "60", "-params", "learning_starts:50", "-optimize", "--n-trials", "2"),
        *("--sampler", "random", "--pruner", "none", "--eval-episodes", "1", "--no-optim-plots"),
        *("--optimization-log-path", str(tmp_path / "trials")),
    )
    (report,) = (tmp_path / "uacer_sac").glob("report_Pendulum-v1_2-trials-60-random-none_*.pkl")
    with report.open("rb") as file:
        study: optuna.Study = pickle.load(file)
    assert [trial.state for trial in study.trials] == [optuna.trial.TrialState.COMPLETE] * 2
    for trial in study.trials:
        model = UACERSAC.load(tmp_path / "trials" / f"trial_{trial.number}" / "best_model.zip")
        sampled = convert_uacer_sac_params(trial.params)
        assert model.critic.n_critics == sampled["policy_kwargs"]["n_critics"]
        assert model.policy.net_arch == sampled["policy_kwargs"]["net_arch"]
        assert model.policy.diversity == sampled["policy_kwargs"]["diversity"]
        assert (model.batch_size, model.gamma, model.tau) == (
            sampled["batch_size"],
            sampled["gamma"],
            sampled["tau"],
        )
        assert model.aggregation == make_aggregation(sampled["aggregation"], **sampled["aggregation_kwargs"])


def test_the_zoo_sac_still_trains(tmp_path: Path) -> None:
    options = [
        "-n",
        "60",
        "--eval-freq",
        "-1",
        "-params",
        "learning_starts:40",
        'policy_kwargs:"dict(net_arch=[16])"',
    ]
    train(tmp_path, *options, algo="sac")
    model = SAC.load(tmp_path / "sac" / "Pendulum-v1_1" / "Pendulum-v1.zip")
    assert type(model) is SAC and model.num_timesteps == 60 and model._n_updates == 20


@pytest.mark.filterwarnings("ignore:'sb3_uacer.zoo.__main__' found in sys.modules:RuntimeWarning")
def test_module_entry_point_registers_before_the_zoo_parses_its_options(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delitem(rl_zoo3.ALGOS, "uacer_sac", raising=False)
    monkeypatch.setattr(sys, "argv", ["sb3_uacer/zoo/__main__.py", "train", "-h"])
    with pytest.raises(SystemExit) as excinfo:
        runpy.run_module("sb3_uacer.zoo", run_name="__main__")
    assert excinfo.value.code == 0
    assert "uacer_sac" in capsys.readouterr().out
    assert sys.argv == ["sb3_uacer/zoo/__main__.py", "train", "-h"]


def test_sb3_uacer_env_ids_train_through_the_zoo(tmp_path: Path) -> None:
    pendulum = yaml.safe_load(Path(CONFIG).read_text())["Pendulum-v1"]
    config = tmp_path / "view.yml"
    config.write_text(yaml.safe_dump({"sb3_uacer/Pendulum-Protagonist-v0": pendulum}))
    main(
        [
            "train",
            *("--algo", "uacer_sac", "--env", "sb3_uacer/Pendulum-Protagonist-v0", "-conf", str(config)),
            *("-f", str(tmp_path / "logs"), "--seed", "1", "--verbose", "0", "--eval-freq", "-1", "-n", "60"),
            *("-params", "learning_starts:40", 'policy_kwargs:"dict(n_critics=2, net_arch=[8])"'),
        ]
    )
    # The zoo names run folders after the id with "/" replaced by "-".
    run = tmp_path / "logs" / "uacer_sac" / "sb3_uacer-Pendulum-Protagonist-v0_1"
    model = UACERSAC.load(run / "sb3_uacer-Pendulum-Protagonist-v0.zip")
    assert model.num_timesteps == 60 and model.critic.n_critics == 2 and model._n_updates == 20


def test_unknown_script_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as excinfo:
        main(["plot_train"])
    assert excinfo.value.code == 2
    assert "invalid choice: 'plot_train'" in capsys.readouterr().err


@pytest.mark.parametrize("algo", [["--algo", "uacer_sac"], ["--algo=uacer_sac"]])
def test_train_without_a_config_gets_the_shipped_one(algo: list[str]) -> None:
    options = [*algo, "--env", "Pendulum-v1"]
    flag, path, *given = _zoo_options("train", options)  # first: a -conf of the user's would win
    assert given == options and flag == "-conf"
    assert Path(path).read_text() == Path(CONFIG).read_text()


@pytest.mark.parametrize(
    "options",
    [
        ["--conf", "mine.yml", "--algo", "uacer_sac"],  # the zoo's prefixes of --conf-file
        ["--conf-f=mine.yml", "--alg", "uacer_sac"],
        ["-conf", "mine.yml", "--algo=uacer_sac"],
    ],
)
def test_a_config_in_any_of_the_zoos_spellings_wins_over_the_shipped_one(options: list[str]) -> None:
    zoo = argparse.ArgumentParser()  # what the zoo's parser makes of the options: the last value wins
    zoo.add_argument("--algo")
    zoo.add_argument("-conf", "--conf-file", dest="conf_file")
    assert zoo.parse_args(_zoo_options("train", options)).conf_file == "mine.yml"


def test_dm_control_runs_evaluate_over_the_configs_horizon() -> None:
    options = ["--algo", "uacer_sac", "--env", "dm_control/walker-run-v0"]
    assert _zoo_options("train", options)[-2:] == ["--eval-env-kwargs", "max_episode_steps:500"]
    for given in (["--eval-env-kwargs", "max_episode_steps:100"], ["--env-kwargs", "max_episode_steps:100"]):
        assert "max_episode_steps:500" not in _zoo_options("train", [*options, *given])
    # -params env_kwargs replace the config's for training: the evaluation follows them
    for spelling in ("-params", "--hyperparams"):
        given = [spelling, "learning_starts:10", "env_kwargs:dict(max_episode_steps=300)"]
        assert _zoo_options("train", [*options, *given])[-2:] == [
            "--eval-env-kwargs",
            "max_episode_steps:300",
        ]


@pytest.mark.parametrize(
    ("script", "options"),
    [
        ("train", ["--algo", "uacer_sac", "-conf", CONFIG]),
        ("train", ["--algo", "uacer_sac", f"--conf-file={CONFIG}"]),
        ("train", ["--algo", "sac", "--env", "Pendulum-v1"]),
        ("enjoy", ["--algo", "uacer_sac", "--env", "Pendulum-v1"]),
    ],
)
def test_a_named_config_another_algo_or_enjoy_keep_their_options(script: str, options: list[str]) -> None:
    assert _zoo_options(script, options) == options


def test_a_run_with_no_config_uses_the_shipped_settings(tmp_path: Path) -> None:
    train(tmp_path, "-n", "60", "-params", "learning_starts:40", "batch_size:16")
    model = UACERSAC.load(tmp_path / "uacer_sac" / "Pendulum-v1_1" / "Pendulum-v1.zip")
    assert yaml.safe_load(Path(CONFIG).read_text())["Pendulum-v1"]["learning_rate"] == 1e-3
    assert model.lr_schedule(1.0) == 1e-3 and model.critic.n_critics == 5  # the shipped config's


def test_options_before_the_script_name_the_command_to_type(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as excinfo:
        main(["--algo", "uacer_sac", "--env", "Pendulum-v1"])
    assert excinfo.value.code == 2
    assert (
        "the zoo script comes first (train or enjoy or record_video): python -m sb3_uacer.zoo train --algo uacer_sac --env Pendulum-v1"
        in capsys.readouterr().err
    )
    with pytest.raises(SystemExit):
        main(["--algo", "uacer_sac", "--env", "Pendulum-v1", "enjoy", "-n", "10"])
    assert (
        "python -m sb3_uacer.zoo enjoy --algo uacer_sac --env Pendulum-v1 -n 10\n" in capsys.readouterr().err
    )


def test_the_entry_point_sets_glibcs_malloc_before_the_script(monkeypatch: pytest.MonkeyPatch) -> None:
    import sb3_uacer.zoo.__main__ as entry

    called: list[str] = []
    monkeypatch.setattr(entry, "tune_process", lambda: called.append("malloc"))
    monkeypatch.setitem(entry.SCRIPTS, "train", lambda: called.append("train"))
    main(["train"])
    assert called == ["malloc", "train"]


def test_the_entry_point_names_a_bad_malloc_choice(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("SB3_UACER_MALLOC", "off")
    with pytest.raises(SystemExit) as stopped:
        main(["train"])
    assert stopped.value.code == 2
    assert "error: SB3_UACER_MALLOC must be 'keep' or 'default', got 'off'" in capsys.readouterr().err


def test_record_video_is_the_zoos_with_uacer_sac_registered(capsys: pytest.CaptureFixture[str]) -> None:
    """rl_zoo3's record_video runs only as a main module; its --algo choices list uacer_sac."""
    with pytest.raises(SystemExit) as exit_:
        main(["record_video", "-h"])
    assert exit_.value.code == 0
    usage = capsys.readouterr().out
    assert usage.startswith("usage: python -m sb3_uacer.zoo record_video ")
    assert "--output-folder" in usage and "uacer_sac" in usage
