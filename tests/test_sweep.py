"""Studies: a tiny one through the local pool and Ray (skip, resume, restart, a failing run), the plan,
study errors."""

import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from sb3_uacer import experiment, sweep
from sb3_uacer.__main__ import main as cli
from sb3_uacer.envs import RobustnessGrid
from sb3_uacer.evaluation import RobustnessRecord, load_robustness_record

CONFIGS = Path(__file__).resolve().parents[1] / "zoo_configs" / "adversarial"
TINY = [
    "env_kwargs:{horizon: 30}",
    "evaluation.every_iterations:100",  # only the last iteration evaluates: one 11 x 11 grid per run
    "protagonist.learning_starts:20",
    "adversary.learning_starts:20",
    "protagonist.policy_kwargs:{net_arch: [8], n_critics: 2}",
    "adversary.policy_kwargs:{net_arch: [8], n_critics: 2}",
    "protagonist.buffer_size:1000",  # a replay buffer of 1e6 costs ~0.5 s per checkpoint
    "adversary.buffer_size:1000",
]


def write_study(folder: Path, **study: object) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "study.yml"
    path.write_text(yaml.safe_dump({"tasks": ["Pendulum"], "params": TINY, "workers": 2, **study}))
    return path


def run_folders(output: Path) -> set[str]:
    return {path.parent.relative_to(output).as_posix() for path in output.glob("*/*/seed_*/protagonist.zip")}


def write_tiny_study(folder: Path) -> Path:
    """2 configs x 2 seeds, 2 iterations on Pendulum, into ``folder/runs``."""
    configs = [str(CONFIGS / "sac.yml"), str(CONFIGS / "qarl_uacer.yml")]
    return write_study(folder, output=str(folder / "runs"), configs=configs, seeds=[0, 1], n_iterations=2)


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny study through the local pool, one of its folders half made before."""
    study = write_tiny_study(tmp_path_factory.mktemp("study"))
    half_made = sweep.load_study(study).runs[1].folder  # killed while writing its first checkpoint
    (half_made / "checkpoint" / ".checkpoint-000001-x").mkdir(parents=True)
    (half_made / "robustness.npz").write_text("stale")
    assert sweep.main(["--config", str(study)]) == 0
    return study


def test_the_local_pool_trains_every_run_and_writes_the_report(tiny_study: Path) -> None:
    output = tiny_study.parent / "runs"
    runs = sweep.load_study(tiny_study).runs
    assert run_folders(output) == {run.name for run in runs} and len(runs) == 4
    for name in run_folders(output):
        run = output / name
        assert load_robustness_record(run / "robustness.npz").iterations.tolist() == [2]
        log = (run / sweep.LOG_FILE).read_text()
        assert "python -m sb3_uacer train --config" in log and log.rstrip().endswith("finished")
        command = (run / "command.txt").read_text()
        assert f"--seed {name[-1]} -n 2 --log-folder {output}" in command
    assert (runs[2].folder / "adversary.zip").is_file()  # QARL's adversary
    summary = json.loads((output / "report" / "summary.json").read_text())["Pendulum"]
    labels = {run.folder.parent.name for run in runs}
    assert {method: entry["seeds"] for method, entry in summary.items()} == {
        label: [0, 1] for label in labels
    }
    heading = (output / "report" / "report.md").read_text().splitlines()[0]
    assert heading == f"# Robustness report of {output} (study {tiny_study})"


def test_a_second_sweep_skips_the_finished_runs(tiny_study: Path, capsys: pytest.CaptureFixture[str]) -> None:
    output = tiny_study.parent / "runs"
    models = {path: path.stat().st_mtime_ns for path in output.glob("*/*/seed_*/*.zip")}
    assert sweep.main(["--config", str(tiny_study), "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert "4 runs (0 to start, 0 to resume, 4 finished)" in printed
    assert f"skip     {sweep.load_study(tiny_study).runs[3].name}  finished (iteration 2)" in printed
    assert sweep.main(["--config", str(tiny_study)]) == 0
    assert "0 done, 4 skipped, 0 failed" in capsys.readouterr().out
    assert {path: path.stat().st_mtime_ns for path in output.glob("*/*/seed_*/*.zip")} == models


def test_a_failed_run_is_reported_the_others_finish_and_resume(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "broken.yml"  # passes load_config; the agent cannot be built
    broken.write_text(
        yaml.safe_dump(
            {"Pendulum": {"method": "sac", "label": "broken", "protagonist": {"aggregation": "bogus"}}}
        )
    )
    output = tmp_path / "runs"
    configs = [str(CONFIGS / "sac.yml"), str(broken)]
    study = write_study(tmp_path, output=str(output), configs=configs, seeds=[0], n_iterations=1)
    run = sweep.load_study(study).runs[0]
    assert sweep.main(["--config", str(study)]) == 1
    printed = capsys.readouterr().out
    log = output / "Pendulum" / "broken" / "seed_0" / sweep.LOG_FILE
    assert "1 done, 0 skipped, 1 failed" in printed
    assert (
        f"| Pendulum/broken/seed_0 | ConfigError: {broken} [Pendulum]: bad protagonist settings: unknown "
        "aggregation 'bogus'" in printed
    )
    assert f"tdu | {log} |" in printed
    assert "Traceback (most recent call last)" in log.read_text()
    assert run_folders(output) == {run.name}
    summary = json.loads((output / "report" / "summary.json").read_text())
    assert list(summary["Pendulum"]) == [run.folder.parent.name]

    study = write_study(tmp_path, output=str(output), configs=configs, seeds=[0], n_iterations=2)
    assert sweep.main(["--config", str(study), "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert f"resume   {run.name}  from iteration 1 of 2" in printed
    assert "restart  Pendulum/broken/seed_0  no checkpoint" in printed
    assert sweep.main(["--config", str(study)]) == 1
    assert load_robustness_record(run.folder / "robustness.npz").iterations.tolist() == [1, 2]
    assert (run.folder / "command.txt").read_text().splitlines()[-1].endswith("--resume")
    assert log.read_text().count("Traceback") == 2  # a restart keeps the earlier attempts' log


@pytest.fixture
def local_ray() -> Iterator[None]:
    """A real Ray instance on this machine, as a cluster of 2 CPUs."""
    import ray

    ray.init(num_cpus=2, include_dashboard=False)
    yield
    ray.shutdown()


def test_ray_gives_the_same_runs_and_report(tiny_study: Path, tmp_path: Path, local_ray: None) -> None:
    study = write_tiny_study(tmp_path)
    assert sweep.main(["--config", str(study), "--ray"]) == 0
    local, on_ray = tiny_study.parent / "runs", tmp_path / "runs"
    assert run_folders(on_ray) == run_folders(local)
    for name in run_folders(local):  # same seeds, one thread each, on CPU: the same training
        records = [load_robustness_record(output / name / "robustness.npz") for output in (local, on_ray)]
        assert records[0].robustness.tolist() == records[1].robustness.tolist()
        assert "threads" in (on_ray / name / sweep.LOG_FILE).read_text()
    summaries = [json.loads((output / "report" / "summary.json").read_text()) for output in (local, on_ray)]
    assert summaries[0] == summaries[1]


def test_without_ray_the_error_says_how_to_install_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    study = write_study(tmp_path, output="runs", configs=[str(CONFIGS / "sac.yml")], seeds=[0])
    with pytest.raises(SystemExit) as stopped:
        sweep.main(["--config", str(study), "--ray", "auto"])
    assert stopped.value.code == 2
    assert "error: --ray needs Ray: pip install 'sb3-uacer[ray]'" in capsys.readouterr().err


def write_model(path: Path, content: str) -> None:
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("data", content)


def write_checkpoint(folder: Path, iteration: int, agents: tuple[str, ...]) -> None:
    checkpoint = folder / "checkpoint" / f"checkpoint-{iteration:06d}-x"
    checkpoint.mkdir(parents=True)
    state = {"iteration": iteration, "models": dict.fromkeys(agents, "sb3_uacer.UACERSAC")}
    (checkpoint / "trainer.json").write_text(json.dumps(state))
    for agent in agents:
        write_model(checkpoint / f"{agent}.zip", f"{agent} at {iteration}")
    (folder / "checkpoint" / "LATEST").write_text(checkpoint.name)


def test_the_plan_reads_the_checkpoint_and_the_final_models(tmp_path: Path) -> None:
    """Finished: the final models are the last checkpoint's (their zips' members), whatever their file times."""
    run = sweep.Run(Path("c.yml"), "Pendulum", 0, 2, (), tmp_path, tmp_path / "Pendulum" / "x" / "seed_0")
    assert sweep.plan(run) == ("start", 0)
    run.folder.mkdir(parents=True)
    assert sweep.plan(run) == ("restart", 0)
    write_checkpoint(run.folder, 2, ("protagonist", "adversary"))
    assert sweep.plan(run) == ("resume", 2)  # killed before the final models were saved
    for agent in ("protagonist", "adversary"):
        write_model(run.folder / f"{agent}.zip", f"{agent} at 2")
    assert sweep.plan(run) == ("skip", 2)
    assert sweep.plan(dataclasses.replace(run, n_iterations=3)) == ("resume", 2)
    latest = run.folder / "checkpoint" / "LATEST"
    os.utime(run.folder / "adversary.zip", ns=(0, latest.stat().st_mtime_ns - 10**9))
    assert sweep.plan(run) == ("skip", 2)  # copied by a cp -r or tar that gave it an older time
    write_model(run.folder / "adversary.zip", "adversary at 1")
    assert sweep.plan(run) == ("resume", 2)  # a model of an earlier, shorter budget
    (run.folder / "adversary.zip").write_text("torn")
    assert sweep.plan(run) == ("resume", 2)
    (run.folder / "adversary.zip").unlink()
    assert sweep.plan(run) == ("resume", 2)


def test_a_run_whose_checkpoint_was_removed_keeps_its_results(tmp_path: Path) -> None:
    run = sweep.Run(Path("c.yml"), "Pendulum", 0, 2, (), tmp_path, tmp_path / "Pendulum" / "x" / "seed_0")
    record = RobustnessRecord.empty(RobustnessGrid("mass", (1.0,), "length", (1.0,)), 1, False, 0)
    for iteration in (1, 2):
        record = record.append(iteration, 10 * iteration, np.zeros((1, 1, 1)), 0.1)
    record.save(run.folder / "robustness.npz")
    assert sweep.plan(run) == ("restart", 0)  # killed before its first checkpoint: nothing to continue
    (run.folder / "protagonist.zip").write_text("model")
    assert sweep.plan(run) == ("skip", 2)  # finished, its checkpoint/ removed to free the disk
    assert sweep.plan(dataclasses.replace(run, n_iterations=3)) == ("resume", 0)
    (run.folder / "robustness.npz").write_text("torn")
    assert sweep.plan(run) == ("resume", 0)


def test_relative_paths_are_relative_to_the_current_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "configs").mkdir()
    (tmp_path / "configs" / "sac.yml").write_text((CONFIGS / "sac.yml").read_text())
    study_path = write_study(tmp_path / "studies", output="runs", configs=["configs/sac.yml"], seeds=[3])
    monkeypatch.chdir(tmp_path)
    study = sweep.load_study("studies/study.yml")
    assert study.output == tmp_path / "runs" and study.report == tmp_path / "runs" / "report"
    (run,) = study.runs
    assert run.config == tmp_path / "configs" / "sac.yml" and run.folder.parents[2] == tmp_path / "runs"
    monkeypatch.chdir(tmp_path / "studies")
    with pytest.raises(sweep.StudyError, match="relative paths are relative to the current folder"):
        sweep.load_study(study_path)


def test_task_params_and_resources(tmp_path: Path) -> None:
    study = sweep.load_study(
        write_study(
            tmp_path,
            output="runs",
            configs=[str(CONFIGS / "rarl.yml")],
            tasks=["Pendulum", "cartpole-swingup_sparse"],
            seeds=[0],
            params=["n_iterations:7"],
            task_params={"Pendulum": ["n_iterations:3", "episodes_per_agent:2"]},
            threads_per_run=3,
        )
    )
    pendulum, cartpole = study.runs
    assert (pendulum.task, pendulum.n_iterations) == ("Pendulum", 3)
    assert pendulum.params == ("n_iterations:7", "n_iterations:3", "episodes_per_agent:2")
    assert (cartpole.task, cartpole.n_iterations, cartpole.params) == (
        "CartpoleSwingupSparse",
        7,
        ("n_iterations:7",),
    )
    assert study.resources() == (2, 3) and study.resources(workers=5, threads=1) == (5, 1)


def test_variants_run_each_config_once_per_variant(tmp_path: Path) -> None:
    variants = {
        "k3": [{"protagonist.policy_kwargs.n_critics": 3}, {"adversary.policy_kwargs.n_critics": 3}],
        "k4": ["protagonist.policy_kwargs.n_critics:4", "adversary.policy_kwargs:{n_critics: 4}"],
    }
    configs = [str(CONFIGS / "rarl_uacer.yml"), str(CONFIGS / "qarl_uacer.yml")]
    study = sweep.load_study(
        write_study(tmp_path, output="runs", configs=configs, seeds=[0, 1], variants=variants)
    )
    assert len(study.runs) == 2 * 2 * 2
    labels = {run.folder.parent.name for run in study.runs}
    assert labels == {"qarl_uacer_k3", "qarl_uacer_k4", "rarl_uacer_k3", "rarl_uacer_k4"}
    k3 = next(run for run in study.runs if run.folder.parent.name == "rarl_uacer_k3")
    assert k3.params[len(TINY) :] == (
        "protagonist.policy_kwargs.n_critics:3",
        "adversary.policy_kwargs.n_critics:3",
        "label:'rarl_uacer_k3'",
    )
    for run in study.runs:
        config = experiment.load_config(run.config, run.task, list(run.params))
        k = int(run.folder.parent.name[-1])
        assert config["label"] == run.folder.parent.name
        assert config["protagonist"]["policy_kwargs"]["n_critics"] == k
        assert config["adversary"]["policy_kwargs"]["n_critics"] == k

    named = {"named": {"label": "mine", "protagonist.learning_rate": 1e-3}}  # one mapping of overrides
    study = sweep.load_study(
        write_study(tmp_path, output="runs", configs=configs[:1], seeds=[0], variants=named)
    )
    (run,) = study.runs
    config = experiment.load_config(run.config, run.task, list(run.params))
    assert (
        run.folder.parent.name == config["label"] == "mine" and config["protagonist"]["learning_rate"] == 1e-3
    )


SAC = str(CONFIGS / "sac.yml")
VALID = {"output": "runs", "configs": [SAC], "tasks": ["Pendulum"], "seeds": [0]}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"seed": [1]}, r"unknown key 'seed'; allowed: output, configs, tasks, seeds, n_iterations"),
        ({"seeds": "0"}, r"seeds must be list, got .0."),
        ({"params": [], "seeds": []}, r"seeds must be a non-empty list of int, got \[\]"),
        ({"seeds": [0, True]}, r"seeds must be a non-empty list of int, got \[0, True\]"),
        ({"seeds": [1, 1]}, r"seeds names 1 twice"),
        (
            {"seeds": [0, -1]},
            r"seeds must be integers >= 0 \(each names its runs' folders: seed_<n>\), got -1$",
        ),
        ({"seeds": [0.5]}, r"seeds must be a non-empty list of int, got \[0.5\]"),
        (
            {"device": "bogus"},
            r"device must be 'auto' or a torch device such as 'cpu', 'cuda' or 'cuda:0', got 'bogus'$",
        ),
        (
            {"params": ["protagonist.foo:1"]},
            r".*sac.yml \[Pendulum\] protagonist: unknown key 'foo'; allowed \(arguments of UACERSAC\): ",
        ),
        (
            {"params": ["method_kwargs:{x: 1}"]},
            r".*sac.yml \[Pendulum\] method_kwargs: unknown key 'x'; allowed for method 'sac': none$",
        ),
        (
            {"params": ["label:'../up'"]},
            r".*sac.yml \[Pendulum\]: label must be a folder name .*, got '../up'$",
        ),
        ({"workers": 0}, r"workers must be >= 1, got 0"),
        ({"n_iterations": 2.5}, r"n_iterations must be int, got 2.5"),
        ({"configs": ["missing.yml"]}, r"configs: .*missing.yml does not exist"),
        ({"configs": [SAC, SAC]}, r"configs .*sac.yml and .*sac.yml both write .*seed_0 \(the same config"),
        ({"tasks": ["Pendulm"]}, r"tasks: unknown task 'Pendulm'; allowed: .*Pendulum"),
        ({"tasks": ["walker-run", "WalkerRun"]}, r"tasks names 'WalkerRun' twice"),
        ({"task_params": {"WalkerRun": []}}, r"task_params: 'WalkerRun' is not in tasks \(Pendulum\)"),
        ({"task_params": {"Pendulum": "a:1"}}, r"task_params: Pendulum must be a list of str, got .a:1."),
        (
            {"params": ["n_iteration:3"]},
            r".*sac.yml \[Pendulum\]: unknown key 'n_iteration'; allowed: adversary",
        ),
        ({"variants": {"k 3": []}}, r"variants: a name must be letters, digits, '_', '.' or '-', got 'k 3'"),
        ({"variants": {"k3": "n_critics:3"}}, r"variants: k3 must be a list of overrides, got 'n_critics:3'"),
        (
            {"variants": {"k3": [3]}},
            r"variants: k3: an override is a key:value string or a \{key: value\} mapping, got 3",
        ),
        (
            {"variants": {"k3": ["n_critics:3"]}},
            r".*sac.yml \[Pendulum\]: unknown key 'n_critics'.* \(variant k3\)$",
        ),
        (
            {"variants": {"a": [{"label": "same"}], "b": ["label:same"]}},
            r"configs .*sac.yml \(variant a\) and .*sac.yml \(variant b\) both write .*same/seed_0",
        ),
    ],
)
def test_study_errors_name_the_file_and_key(tmp_path: Path, change: dict, message: str) -> None:
    path = tmp_path / "study.yml"
    path.write_text(yaml.safe_dump({**VALID, **change}))
    with pytest.raises(sweep.StudyError, match=rf"^{path}: {message}"):
        sweep.load_study(path)


def test_a_missing_key_stops_the_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "study.yml"
    path.write_text(yaml.safe_dump({"output": "runs", "configs": [SAC], "tasks": ["Pendulum"]}))
    with pytest.raises(SystemExit) as stopped:
        cli(["sweep", "--config", str(path)])
    assert stopped.value.code == 2
    assert (
        f"error: {path}: missing key 'seeds'; required: output, configs, tasks, seeds"
        in capsys.readouterr().err
    )


def test_a_dry_run_stops_at_what_the_runs_would_fail_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "study.yml"
    study = {**VALID, "output": str(tmp_path / "runs"), "params": ["method:qarl", "method_kwargs:{seed: -1}"]}
    path.write_text(yaml.safe_dump(study))
    with pytest.raises(SystemExit) as stopped:
        sweep.main(["--config", str(path), "--dry-run"])
    assert stopped.value.code == 2
    assert (
        f"error: {path}: {SAC} [Pendulum] method_kwargs: seed must be an integer >= 0, got -1"
        in capsys.readouterr().err
    )
    assert not (tmp_path / "runs").exists()


def _die_on_seed_zero(run: sweep.Run, threads: int, results: Connection) -> None:
    """A run process that dies without reporting (as a kill or the OOM killer does) for seed 0."""
    if run.seed == 0:
        os._exit(3)
    results.send(None)


def test_a_run_process_that_dies_is_a_failed_run_and_the_others_go_on(tmp_path: Path) -> None:
    runs = list(sweep.load_study(write_tiny_study(tmp_path)).runs)
    progress = sweep.Progress(len(runs), 0)
    results = sweep.run_local(runs, 2, 1, progress, worker=_die_on_seed_zero)
    progress.close()
    assert {run.seed: error for run, error in results.items()} == {
        0: "the run's process exited with code 3 before reporting",
        1: None,
    }


def _signalled_while_training(run: sweep.Run, threads: int) -> str | None:
    os.kill(os.getpid(), signal.SIGTERM if run.seed == 0 else signal.SIGINT)
    time.sleep(60)  # the signal's handler stops the run long before
    return None


def _signalled_run_worker(run: sweep.Run, threads: int, results: Connection) -> None:
    """The sweep's own worker, in a run process whose training gets a signal (a kill of that process)."""
    sweep.train_run = _signalled_while_training  # this process's module: the worker looks it up there
    sweep._pool_worker(run, threads, results)


def test_a_signalled_run_process_reports_why_it_stopped(tmp_path: Path) -> None:
    runs = list(sweep.load_study(write_tiny_study(tmp_path)).runs)[:2]
    progress = sweep.Progress(len(runs), 0)
    started = time.monotonic()
    results = sweep.run_local(runs, 2, 1, progress, worker=_signalled_run_worker)
    progress.close()
    assert {run.seed: error for run, error in results.items()} == {
        0: "the run's process was stopped by SIGTERM",
        1: "the run's process was stopped by SIGINT",
    }
    assert time.monotonic() - started < 30


@contextmanager
def live_sweep(tmp_path: Path, **popen: Any) -> Iterator[tuple[subprocess.Popen, sweep.Run, int]]:
    """A one-run sweep (500 iterations) in its own process once the run has a checkpoint: the sweep's
    process, the run and the run's process id."""
    study = write_study(
        tmp_path,
        output=str(tmp_path / "runs"),
        configs=[str(CONFIGS / "sac.yml")],
        seeds=[0],
        n_iterations=500,
    )
    run = sweep.load_study(study).runs[0]
    latest = run.folder / "checkpoint" / "LATEST"
    command = [sys.executable, "-m", "sb3_uacer", "sweep", "--config", str(study), "--workers", "1"]
    with subprocess.Popen(command, **popen) as process:
        deadline = time.monotonic() + 300
        while not latest.is_file() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert latest.is_file(), "no checkpoint within 300 s"
        children = Path(f"/proc/{process.pid}/task/{process.pid}/children").read_text().split()
        # the run's process (multiprocessing's resource tracker, the other child, ends after the sweep)
        (pid,) = [pid for pid in children if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()]
        yield process, run, int(pid)


def test_sigterm_stops_the_runs_processes_and_keeps_their_checkpoints(tmp_path: Path) -> None:
    """A scheduler's SIGTERM: exit status 130, no run process left behind, the last checkpoint loadable."""
    with live_sweep(tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as (
        process,
        run,
        pid,
    ):
        process.send_signal(signal.SIGTERM)
        try:
            _, stderr = process.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            for each in (process.pid, pid):
                os.kill(each, signal.SIGKILL)
            raise
    assert process.returncode == 130
    assert "interrupted: the runs keep their checkpoints; run the sweep again to resume" in stderr
    assert "leaked" not in stderr  # the run's process unwound and released its semaphores
    assert not Path(f"/proc/{pid}").exists(), "the run's process was left running"
    assert (run.folder / sweep.LOG_FILE).read_text().splitlines()[-1].endswith(" stopped by SIGTERM")
    config = experiment.load_config(CONFIGS / "sac.yml", "Pendulum", TINY)
    resumed = experiment.AdversarialTrainer.load(
        run.folder / "checkpoint", env=experiment.task_env("Pendulum", config), callbacks=[], log_folder=None
    )
    assert 1 <= resumed.iteration < 500


def test_a_live_run_is_locked_and_its_process_stops_when_the_sweep_is_killed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A second sweep (or train) on a run that another sweep trains fails and leaves it alone; a sweep
    killed by SIGKILL (no chance to terminate its runs) takes its run's process with it."""
    with live_sweep(tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) as (process, run, pid):
        monkeypatch.setattr(sweep, "tune_process", lambda: None)  # this test process's malloc stays
        error = sweep.train_run(run, threads=1)
        message = f"{run.folder} is being trained by another process (it holds {experiment.run_lock_file(run.folder)})"
        assert error is not None and error.startswith(f"RunInUse: {message}: one sweep or train")
        with pytest.raises(experiment.RunInUse, match=re.escape(message)):
            experiment.train(CONFIGS / "sac.yml", "Pendulum", 0, 500, run.output, params=TINY, resume=True)
        process.kill()
        process.wait()
    deadline = time.monotonic() + 120
    while Path(f"/proc/{pid}").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not Path(f"/proc/{pid}").exists(), "the run's process outlived its sweep"
    assert (run.folder / sweep.LOG_FILE).read_text().splitlines()[-1].endswith(" stopped by SIGTERM")
    assert sweep.plan(run)[0] == "resume"  # and the next sweep can take it
