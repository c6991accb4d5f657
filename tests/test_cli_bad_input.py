"""Bad input on the command line: one line naming the bad value and what is allowed, exit status 2, no
traceback, checked before any work, nothing lost (repeated YAML keys, output folders that cannot be
written, broken run folders, settings out of range, a missing GPU, options in the wrong place)."""

import errno
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import pytest
import torch
import yaml

import sb3_uacer.report
from sb3_uacer import experiment, sweep
from sb3_uacer.__main__ import build_parser, main
from sb3_uacer.evaluation import worst_case

TINY_CONFIG = """\
Pendulum:
  method: rarl
  label: tiny
  n_iterations: 1
  episodes_per_agent: 1
  env_kwargs: {horizon: 30}
  evaluation: {every_iterations: 1, n_eval_episodes: 1}
  protagonist: {learning_starts: 20, buffer_size: 1000, policy_kwargs: {net_arch: [8], n_critics: 2}}
  adversary: {learning_starts: 20, buffer_size: 1000, policy_kwargs: {net_arch: [8], n_critics: 2}}
"""


def refused(capsys: pytest.CaptureFixture[str], argv: list[str], run: Callable = main) -> str:
    """The one-line error of ``run(argv)``, which must exit with status 2 and no traceback."""
    with pytest.raises(SystemExit) as stopped:
        run(argv)
    assert stopped.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return " ".join(err.split())


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yml"
    path.write_text(TINY_CONFIG)
    return path


@pytest.fixture
def no_training(monkeypatch: pytest.MonkeyPatch) -> None:
    """Building a run's agents fails the test: what is refused is refused before (and a missing refusal
    fails at once rather than training)."""

    def build(*args, **kwargs):
        raise AssertionError("the run's agents were built: the bad input was not refused before")

    monkeypatch.setattr(experiment, "build_trainer", build)


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One tiny finished run (1 iteration of 30-step episodes): copy it before changing it."""
    folder = tmp_path_factory.mktemp("run")
    config = folder / "tiny.yml"
    config.write_text(TINY_CONFIG)
    torch.set_num_threads(1)
    _, run = experiment.train(config, "Pendulum", log_folder=folder / "logs", progress_bar=False)
    return run


@pytest.fixture
def run_copy(finished_run: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(finished_run, tmp_path / "run"))


@pytest.fixture
def read_only(monkeypatch: pytest.MonkeyPatch) -> Callable[[Path], None]:
    """Make a folder read-only as a read-only mount does (the tests run as root, which file modes do not
    stop): a temporary file in it (``tempfile.mkstemp``: the commands' check and ``write_atomic``) fails."""
    folders: list[Path] = []
    real = tempfile.mkstemp

    def mkstemp(*args, dir=None, **kwargs):  # tempfile's own names
        if dir is not None and any(Path(dir).resolve().is_relative_to(folder) for folder in folders):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(dir))
        return real(*args, dir=dir, **kwargs)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    return lambda folder: folders.append(Path(folder).resolve())


# 5: a key given twice


def test_a_key_given_twice_in_a_config_is_refused_with_its_line(tmp_path: Path, capsys, no_training) -> None:
    path = tmp_path / "dup.yml"
    path.write_text("Pendulum:\n  method: rarl\n  label: first\n  label: second\n")
    err = refused(capsys, ["train", "--config", str(path), "--env", "Pendulum", "-f", str(tmp_path / "logs")])
    assert err == (
        f"error: {path}: cannot read the config: duplicate key 'label' (line 4): it is already given on "
        "line 3 of the same mapping; give each key once"
    )
    assert not (tmp_path / "logs").exists()


def test_a_task_given_twice_and_a_key_twice_in_a_study_are_refused(
    tiny: Path, tmp_path: Path, capsys
) -> None:
    path = tmp_path / "dup.yml"
    path.write_text(TINY_CONFIG + "Pendulum:\n  method: sac\n")
    with pytest.raises(experiment.ConfigError, match=r"duplicate key 'Pendulum' \(line 10\): .* line 1 "):
        experiment.load_config(path, "Pendulum")
    study = tmp_path / "study.yml"
    study.write_text(
        f"output: {tmp_path / 'out'}\nconfigs: [{tiny}]\ntasks: [Pendulum]\nseeds: [0]\nseeds: [1]\n"
    )
    err = refused(capsys, ["sweep", "--config", str(study), "--dry-run"])
    assert f"error: {study}: cannot read the study: duplicate key 'seeds' (line 5)" in err


def test_a_key_given_twice_in_a_params_value_is_refused_and_a_merge_key_may_be_overridden(
    tiny: Path, tmp_path: Path
) -> None:
    with pytest.raises(experiment.ConfigError, match=r"-params: env_kwargs: .*duplicate key 'horizon'"):
        experiment.load_config(tiny, "Pendulum", ["env_kwargs:{horizon: 30, horizon: 40}"])
    path = tmp_path / "anchors.yml"
    path.write_text(
        "agent: &agent {learning_starts: 20, buffer_size: 1000}\n"
        "Pendulum:\n  method: rarl\n  protagonist:\n    <<: *agent\n    learning_starts: 30\n"
    )
    from sb3_uacer.config_files import read_yaml  # here: the module's other tests run without it

    assert read_yaml(path)["Pendulum"]["protagonist"] == {"learning_starts": 30, "buffer_size": 1000}


def test_an_empty_file_says_so_and_a_yaml_error_names_the_file_in_one_line(tmp_path: Path, capsys) -> None:
    empty = tmp_path / "empty.yml"
    empty.write_text("")
    err = refused(capsys, ["train", "--config", str(empty), "--env", "Pendulum"])
    assert err == f"error: {empty}: the file is empty; expected a mapping of task names to settings"
    err = refused(capsys, ["sweep", "--config", str(empty), "--dry-run"])
    assert err.startswith(f"error: {empty}: the file is empty; expected a mapping of study keys (output, ")
    broken = tmp_path / "broken.yml"
    broken.write_text("Pendulum: [1\n")
    with pytest.raises(experiment.ConfigError) as error:
        experiment.load_config(broken, "Pendulum")
    assert "<unicode string>" not in str(error.value) and f'in "{broken}", line 1' in str(error.value)
    assert "\n" not in str(error.value)


# 6: output folders that are files or cannot be written


def test_train_into_a_file_or_a_read_only_folder_is_refused_before_building(
    tiny: Path, tmp_path: Path, capsys, read_only, no_training
) -> None:
    afile = tmp_path / "afile"
    afile.write_text("mine")
    for folder in (afile, afile / "sub"):
        err = refused(capsys, ["train", "--config", str(tiny), "--env", "Pendulum", "-f", str(folder)])
        assert err == f"error: {folder}/Pendulum/tiny/seed_0: {afile} is not a folder"
    assert afile.read_text() == "mine"
    locked = tmp_path / "ro"
    locked.mkdir()
    read_only(locked)
    err = refused(capsys, ["train", "--config", str(tiny), "--env", "Pendulum", "-f", str(locked)])
    assert (
        err == f"error: {locked}/Pendulum/tiny/seed_0: cannot write files in {locked}: Read-only file system"
    )
    assert list(locked.iterdir()) == []


def test_worst_case_on_a_read_only_run_folder_is_refused_before_the_attack(
    run_copy: Path, capsys, read_only, monkeypatch: pytest.MonkeyPatch
) -> None:
    attacked: list[str] = []
    monkeypatch.setattr(worst_case, "worst_case_evaluation", lambda *a, **k: attacked.append("x"))
    read_only(run_copy)
    err = refused(capsys, ["worst-case", str(run_copy), "-M", "1"])
    assert err == f"error: {run_copy}: cannot write files in it: Read-only file system"
    assert attacked == []


def test_report_into_a_file_or_below_one_is_refused(tmp_path: Path, capsys) -> None:
    runs = tmp_path / "logs"
    (runs / "Pendulum" / "tiny" / "seed_0").mkdir(parents=True)
    afile = tmp_path / "afile"
    afile.write_text("mine")
    assert (
        refused(capsys, ["report", str(runs), "-o", str(afile)])
        == f"error: -o/--out-dir: {afile}: not a folder"
    )
    err = refused(capsys, ["report", str(runs), "-o", str(afile / "sub")])
    assert err == f"error: -o/--out-dir: {afile / 'sub'}: {afile} is not a folder"
    assert afile.read_text() == "mine"


def test_report_into_a_read_only_folder_is_refused(tmp_path: Path, capsys, read_only) -> None:
    runs = tmp_path / "logs"
    (runs / "Pendulum" / "tiny" / "seed_0").mkdir(parents=True)
    read_only(runs)
    err = refused(capsys, ["report", str(runs)])
    assert (
        err == f"error: -o/--out-dir: {runs / 'report'}: cannot write files in {runs}: Read-only file system"
    )


def test_the_quick_start_into_a_file_is_refused(tmp_path: Path, capsys) -> None:
    afile = tmp_path / "afile"
    afile.write_text("mine")
    assert refused(capsys, ["--out", str(afile)]) == f"error: {afile}: not a folder"
    assert afile.read_text() == "mine"


def test_a_video_into_a_file_or_a_read_only_run_folder_is_refused(
    run_copy: Path, tmp_path: Path, capsys, read_only
) -> None:
    pytest.importorskip("PIL")
    afile = tmp_path / "afile"
    afile.write_text("mine")
    err = refused(capsys, ["video", str(run_copy), "--out", str(afile / "v.mp4")])
    assert err == f"error: {afile}: not a folder"
    read_only(run_copy)
    assert (
        refused(capsys, ["video", str(run_copy)])
        == f"error: {run_copy}: cannot write files in it: Read-only file system"
    )


def test_a_study_whose_output_or_report_is_a_file_is_refused_at_the_dry_run(
    tiny: Path, tmp_path: Path, capsys
) -> None:
    afile = tmp_path / "afile"
    afile.write_text("mine")
    for key, study in (
        ("output", {"output": str(afile)}),
        ("report", {"output": str(tmp_path / "out"), "report": str(afile)}),
    ):
        path = tmp_path / "study.yml"
        path.write_text(
            yaml.safe_dump({**study, "configs": [str(tiny)], "tasks": ["Pendulum"], "seeds": [0]})
        )
        err = refused(capsys, ["sweep", "--config", str(path), "--dry-run"])
        assert err == f"error: {path}: {key}: {afile}: not a folder"


def test_an_os_error_in_a_command_is_one_line(tiny: Path, capsys, monkeypatch: pytest.MonkeyPatch) -> None:
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "logs/Pendulum/tiny/seed_0/config.json")

    monkeypatch.setattr(experiment, "train", full)
    err = refused(capsys, ["train", "--config", str(tiny), "--env", "Pendulum"])
    assert err == "error: logs/Pendulum/tiny/seed_0/config.json: No space left on device"


# 7: the sweep's report over runs of different protocols


def test_a_sweep_whose_report_is_refused_still_prints_its_summary(
    tiny: Path, tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch
) -> None:
    output = tmp_path / "out"
    study = tmp_path / "study.yml"
    study.write_text(
        yaml.safe_dump(
            {"output": str(output), "configs": [str(tiny)], "tasks": ["Pendulum"], "seeds": [0, 1]}
        )
    )
    for seed, episodes in ((0, 20), (1, 5)):  # finished runs whose worst cases differ in protocol
        folder = output / "Pendulum" / "tiny" / f"seed_{seed}"
        folder.mkdir(parents=True)
        protocol = {"n_eval_episodes": episodes, "seed": seed}
        (folder / "worst_case.json").write_text(json.dumps({"mean_return": -100.0, "protocol": protocol}))
    monkeypatch.setattr(sweep, "plan", lambda run: ("skip", 1))
    assert main(["sweep", "--config", str(study)]) == 1
    out = capsys.readouterr().out
    assert "0 done, 2 skipped, 0 failed" in out
    assert (
        f"no report: worst-case results of different protocols cannot share one table: {output}/Pendulum/tiny/seed_0"
        in out
    )
    assert "sweep-report-" not in out


def test_a_study_whose_configs_evaluate_differently_is_refused_at_the_dry_run(
    tiny: Path, tmp_path: Path, capsys
) -> None:
    other = tmp_path / "other.yml"
    other.write_text(
        TINY_CONFIG.replace("label: tiny", "label: other").replace("n_eval_episodes: 1", "n_eval_episodes: 2")
    )
    study = tmp_path / "study.yml"
    study.write_text(
        yaml.safe_dump(
            {
                "output": str(tmp_path / "out"),
                "configs": [str(tiny), str(other)],
                "tasks": ["Pendulum"],
                "seeds": [0],
            }
        )
    )
    err = refused(capsys, ["sweep", "--config", str(study), "--dry-run"])
    assert err.startswith(
        f"error: {study}: {tiny} [Pendulum] and {other} [Pendulum] evaluate differently (n_eval_episodes 1 vs 2)"
    )


# 8: broken run folders


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{not json", "config.json: not a run's config.json: not valid JSON (Expecting property name"),
        (
            "[]",
            "config.json: not a run's config.json: expected a JSON object whose config is an object, got []",
        ),
        ('{"config": {"algo": "td3"}}', "config.json: config.algo must be one of sac, uacer_sac, got 'td3'"),
    ],
)
@pytest.mark.parametrize("command", ["worst-case", "video"])
def test_a_broken_config_json_is_named(tmp_path: Path, capsys, command: str, text: str, message: str) -> None:
    (tmp_path / "config.json").write_text(text)
    (tmp_path / "protagonist.zip").write_bytes(b"PK")
    assert refused(capsys, [command, str(tmp_path)]).startswith(f"error: {tmp_path}/{message}")


@pytest.mark.parametrize("command", ["worst-case", "video"])
def test_a_run_folder_with_a_broken_or_foreign_model_is_named(run_copy: Path, capsys, command: str) -> None:
    meta = json.loads((run_copy / "config.json").read_text())
    for key, value, message in (
        ("task", "Walker", "task must be one of "),
        ("seed", -1, "seed must be an integer >= 0"),
    ):
        (run_copy / "config.json").write_text(json.dumps({**meta, key: value}))
        assert message in refused(capsys, [command, str(run_copy)])
    qarl = {**meta, "config": {**meta["config"], "method": "qarl"}}  # QARL observes the temperature too
    (run_copy / "config.json").write_text(json.dumps(qarl))
    err = refused(capsys, [command, str(run_copy)])
    assert err == (
        f"error: {run_copy}/protagonist.zip: its observations have shape (3,), but the run's task (Pendulum, "
        f"method qarl, as {run_copy}/config.json says) has (4,): the model is not this run's"
    )
    (run_copy / "config.json").write_text(json.dumps(meta))
    (run_copy / "protagonist.zip").write_bytes((run_copy / "protagonist.zip").read_bytes()[:3000])
    err = refused(capsys, [command, str(run_copy)])
    assert err.startswith(f"error: {run_copy}/protagonist.zip: cannot load it as a UACERSAC model (")


# 9 and cosmetic: argument types


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["video", "r", "--seed", "-1"], "argument --seed: must be an integer >= 0, got '-1'"),
        (["video", "r", "--width", "0"], "argument --width: must be an integer >= 1, got '0'"),
        (
            ["sweep", "--config", "s.yml", "--workers", "0"],
            "argument --workers: must be an integer >= 1, got '0'",
        ),
        (
            ["sweep", "--config", "s.yml", "--threads-per-run", "-1"],
            "argument --threads-per-run: must be an integer >= 1, got '-1'",
        ),
    ],
)
def test_counts_and_seeds_are_refused_with_the_flag_and_the_value(
    argv: list[str], message: str, capsys
) -> None:
    assert message in refused(capsys, argv, build_parser().parse_args)


@pytest.mark.parametrize("value", ["nan", "inf", "-1"])
def test_gpus_per_run_must_be_finite(value: str, capsys) -> None:
    err = refused(capsys, ["sweep", "--config", "s.yml", "--ray", "--gpus-per-run", value])
    assert f"--gpus-per-run must be a finite number >= 0, and needs --ray, got {float(value):g}" in err


def test_worst_case_help_gives_the_defaults(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["worst-case", "-h"])
    out = " ".join(capsys.readouterr().out.split())
    assert "episodes per iteration (default 5)" in out and "(default 20)" in out


# 10: quick-start options before a command


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--seed", "5", "worst-case", "r"],
            "--seed before the command applies to the quick start only: put it after worst-case",
        ),
        (
            ["--threads", "2", "worst-case", "r"],
            "--threads before the command applies to the quick start only: put it after worst-case",
        ),
        (
            ["-n", "3", "train", "-conf", "c.yml", "--env", "Pendulum"],
            "-n before the command applies to the quick start only: put it after train",
        ),
        (
            ["--out", "x", "report", "r"],
            "--out before the command applies to the quick start only: report has no --out",
        ),
    ],
)
def test_a_quick_start_option_before_a_command_is_refused(argv: list[str], message: str, capsys) -> None:
    assert refused(capsys, argv).startswith(f"error: {message}")


def test_quick_start_options_still_work_alone_and_after_a_command() -> None:
    assert build_parser().parse_args(["--seed", "5", "--threads", "2"]).seed == 5
    assert build_parser().parse_args(["worst-case", "r", "--seed", "5"]).seed == 5


# 11: agent settings out of range


@pytest.mark.parametrize(
    ("param", "message"),
    [
        ("protagonist.batch_size:0", "protagonist.batch_size must be an integer >= 1, got 0"),
        ("protagonist.batch_size:-1", "protagonist.batch_size must be an integer >= 1, got -1"),
        ("adversary.buffer_size:0", "adversary.buffer_size must be an integer >= 1, got 0"),
        ("protagonist.learning_starts:-1", "protagonist.learning_starts must be an integer >= 0, got -1"),
        ("protagonist.gradient_steps:0", "protagonist.gradient_steps must be an integer >= 1, or -1"),
        ("protagonist.tau:.nan", "protagonist.tau must be a number in [0, 1], got nan"),
        ("protagonist.tau:1.5", "protagonist.tau must be a number in [0, 1], got 1.5"),
        ("adversary.gamma:.inf", "adversary.gamma must be a number in [0, 1], got inf"),
    ],
)
def test_agent_settings_out_of_range_are_refused_with_key_and_value(
    tiny: Path, param: str, message: str
) -> None:
    with pytest.raises(experiment.ConfigError) as error:
        experiment.load_config(tiny, "Pendulum", [param])
    assert str(error.value).startswith(f"{tiny} [Pendulum]: {message}")


def test_sb3s_own_forms_of_the_agent_settings_still_build(tiny: Path) -> None:
    params = [
        "protagonist.gradient_steps:-1",
        "protagonist.train_freq:(1, 'episode')",
        "protagonist.tau:1",
        "protagonist.gamma:0",
        "protagonist.learning_starts:0",
    ]
    config = experiment.load_config(tiny, "Pendulum", params)
    trainer = experiment.build_trainer(config, "Pendulum", device="cpu")
    assert trainer.protagonist.gradient_steps == -1 and trainer.protagonist.tau == 1


# 12: a CUDA device on a machine without one


def test_cuda_without_a_gpu_is_refused_and_auto_still_works(
    tiny: Path, tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch, no_training
) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    logs = str(tmp_path / "logs")
    err = refused(
        capsys, ["train", "--config", str(tiny), "--env", "Pendulum", "--device", "cuda", "-f", logs]
    )
    assert (
        "argument --device: 'cuda': torch sees no CUDA GPU here (torch.cuda.is_available() is False)" in err
    )
    assert build_parser().parse_args(["worst-case", "r", "--device", "auto"]).device == "auto"
    with pytest.raises(experiment.ConfigError, match="device 'cuda': torch sees no CUDA GPU here"):
        experiment.train(tiny, "Pendulum", log_folder=logs, device="cuda")  # a sweep's run on Ray
    study = tmp_path / "study.yml"
    study.write_text(
        yaml.safe_dump(
            {
                "output": str(tmp_path / "out"),
                "configs": [str(tiny)],
                "tasks": ["Pendulum"],
                "seeds": [0],
                "device": "cuda:0",
            }
        )
    )
    assert sweep.load_study(study).device == "cuda:0"  # a Ray cluster's nodes may have one
    err = refused(capsys, ["sweep", "--config", str(study), "--dry-run"])
    assert err.startswith(f"error: {study}: device 'cuda:0': torch sees no CUDA GPU here")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    assert experiment.check_device("cuda") == "cuda"
    with pytest.raises(
        experiment.ConfigError, match=r"device 'cuda:1': torch sees 1 CUDA GPU\(s\) here, cuda:0 to cuda:0"
    ):
        experiment.check_device("cuda:1")


# 13: report on a folder below the runs folder


@pytest.mark.parametrize("below", ["Pendulum", "Pendulum/tiny", "Pendulum/tiny/seed_0"])
def test_report_below_the_runs_folder_says_which_one_was_meant(tmp_path: Path, below: str, capsys) -> None:
    runs = tmp_path / "logs"
    (runs / "Pendulum" / "tiny" / "seed_0").mkdir(parents=True)
    (runs / "Pendulum" / "tiny" / "seed_0" / "robustness.npz").write_bytes(b"")
    err = refused(capsys, ["report", str(runs / below)])
    assert err == f"error: RUNS_DIR must hold <task>/<method>/seed_<n>/; did you mean {runs}?"
    assert not (runs / below / "report").exists()


# Ctrl-C


def test_ctrl_c_in_report_or_worst_case_is_one_line_and_status_130(
    run_copy: Path, tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch
) -> None:
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    def run(argv: list[str]) -> int:
        try:
            return main(argv)
        except KeyboardInterrupt:  # not to pytest, which would stop every test
            pytest.fail("Ctrl-C came through as a KeyboardInterrupt (a traceback)")

    monkeypatch.setattr(sb3_uacer.report, "run_command", interrupted)
    assert run(["report", str(tmp_path)]) == 130
    assert capsys.readouterr().err.strip().splitlines() == [
        "interrupted: report stopped (a file it writes is whole or not written)"
    ]
    monkeypatch.setattr(worst_case, "worst_case_evaluation", interrupted)
    assert run(["worst-case", str(run_copy)]) == 130
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (run_copy / "worst_case.json").exists()


# 14: the zoo's scripts


@pytest.mark.parametrize(
    ("error", "message"),
    [
        (ValueError("bad hyperparameter"), "error: ValueError: bad hyperparameter"),
        (TypeError("unexpected keyword 'x'"), "error: TypeError: unexpected keyword 'x'"),
        (
            NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), "afile/uacer_sac"),
            "error: afile/uacer_sac: Not a directory",
        ),
    ],
)
def test_a_zoo_script_error_is_one_line(
    error: Exception, message: str, capsys, monkeypatch: pytest.MonkeyPatch
) -> None:
    zoo = pytest.importorskip("sb3_uacer.zoo.__main__")

    def failing() -> None:
        raise error

    monkeypatch.setitem(zoo.SCRIPTS, "enjoy", failing)
    assert refused(capsys, ["enjoy", "--algo", "uacer_sac", "--env", "Pendulum-v1"], zoo.main) == message
