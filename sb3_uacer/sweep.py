"""``python -m sb3_uacer sweep --config STUDY.yml``: every run of a study in parallel, then the report.

A study file (YAML, read with ``yaml.safe_load``'s loader, which also refuses a key given twice) names
the runs: one per config, task and seed::

    output: runs/study             # required: the log folder of every run (<output>/<task>/<label>/seed_<n>/)
    configs: [zoo_configs/adversarial/sac.yml, zoo_configs/adversarial/qarl_uacer.yml]  # required
    tasks: [Pendulum, walker-run]  # required: names of sb3_uacer.envs.TASKS (dm_control spellings work)
    seeds: [0, 1, 2]               # required: integers >= 0
    n_iterations: 30               # optional: every run's budget, over the configs' and params'
    params: ["protagonist.learning_starts:500"]          # optional: key:value overrides of every run,
                                                         # as `train -params`
    task_params: {Pendulum: ["env_kwargs:{horizon: 30}"]}  # optional: overrides of one task's runs,
                                                           # applied after params
    variants:                      # optional: each config's runs once per variant, with its overrides
      k3: [protagonist.policy_kwargs.n_critics: 3, adversary.policy_kwargs.n_critics: 3]  # (after
      k10: ["protagonist.policy_kwargs.n_critics:10", "adversary.policy_kwargs.n_critics:10"]  # the others)
    workers: 4                     # optional: runs at a time on this machine (default: its cores)
    threads_per_run: 1             # optional: torch/OpenMP threads of a run (default: cores // workers;
                                   # with --ray: 1, and it is the CPUs a run holds)
    device: auto                   # optional: cpu, cuda or auto (the default)
    report: runs/study/report      # optional: the report's folder (default: <output>/report)

A variant is a list of overrides, each a ``key:value`` string (as ``-params``) or a ``{key: value}``
mapping (YAML values); its runs are labelled ``<the config's label>_<variant>`` unless it sets ``label``.

Relative paths (output, configs, report) are relative to the current folder, as in every other command,
not to the study file's folder. What can be checked without building a run is checked before the first
run starts: the keys and their types, the seeds and the device, every config with every task and the
params (``experiment.load_config``: the keys of the config, of its agents and of their policy_kwargs,
and the method_kwargs, which the method's constructor checks), that no two runs share a folder, that
the output and report folders can be written, and that every run evaluates alike (the report puts
robustness records of one evaluation protocol only in its tables).
What needs a run's env or agents built (the values of env_kwargs, of the agents' settings, of the
policy_kwargs of SB3's SAC with QARL or MixedNE-LD) fails at run time, in that run's sweep.log.

Each run trains in its own process (``experiment.train``) with its output, and the traceback if it fails,
in ``<run folder>/sweep.log``; a failed run does not stop the others. A run is finished when its
checkpoint reached n_iterations and its final models (``protagonist.zip``, and ``adversary.zip`` when it
has an adversary) are that checkpoint's. Finished runs are skipped, runs with a checkpoint
resume from it, and a folder without a checkpoint (a run killed or failed in its first iteration) is
emptied, but for its sweep.log, and started again: running the sweep again completes interrupted and
failed runs. A run that another process trains (a second sweep on the folder) fails, untouched
(``experiment.run_lock``). A folder whose checkpoint is gone but that
holds final models is never emptied: with a record that reached n_iterations it is finished (so a
finished run's ``checkpoint/``, most of its disk, may be removed: ~77 GB over the paper's study by
estimate, 67 GB of replay segments, every transition once at (2 x obs + action + 3) float32 per row,
and 10 GB of models, 4 bytes per parameter for the policy and Adam's two moments; see
benchmarks/study_paper.md), otherwise its resume fails and says so.

Ctrl-C or SIGTERM (a scheduler) stops a local sweep with exit status 130 and its runs' processes with
it: each unwinds (a checkpoint or final model being written is discarded, the previous checkpoint
stays) and ends its sweep.log with "stopped by SIGTERM" (or SIGINT); one still running after 30 s is
killed. A run's process that gets such a signal on its own is a failed run, "the run's process was
stopped by SIGTERM". On Ray the interrupted runs' tasks are cancelled (their workers killed).

With ``--ray [ADDRESS]`` each run is a Ray task holding threads_per_run CPUs (default 1) and
``--gpus-per-run`` GPUs (default 0: the run sees no GPU) on the cluster at ADDRESS (``auto``,
``head-node:6379``; ``ray://`` addresses need ``ray[client]``; without ADDRESS: ``RAY_ADDRESS``, else the
latest cluster started on this machine, else a new local instance); ``workers`` is then Ray's business.
On a cluster the output folder and the configs must be on a filesystem every node sees at the same path,
and sb3-uacer must be installed on every node (``pip install 'sb3-uacer[ray]'``).

At the end the report (``sb3_uacer.evaluation.report``: figures and tables) is written over the study's
finished runs; the exit status is 1 when a run failed or the report could not be written (the summary
says why).
"""

from __future__ import annotations

import argparse
import ctypes
import math
import multiprocessing
import os
import re
import shlex
import shutil
import signal
import sys
import tempfile
import threading
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager, redirect_stderr, redirect_stdout
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, Literal

import torch as th
import yaml
from tqdm import tqdm

from sb3_uacer import experiment
from sb3_uacer.adversarial.trainer import LATEST, latest_checkpoint
from sb3_uacer.common.files import zip_members
from sb3_uacer.common.process import tune_process
from sb3_uacer.config_files import find_config, read_yaml
from sb3_uacer.envs import TASKS
from sb3_uacer.evaluation.robustness import load_robustness_record

if TYPE_CHECKING:
    from sb3_uacer.evaluation.report import Report

LOG_FILE = "sweep.log"
STOP_SECONDS = 30.0
"""How long an interrupted sweep waits for a run's process to unwind before it kills it."""
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
STUDY_KEYS: dict[str, type] = {
    "output": str,
    "configs": list,
    "tasks": list,
    "seeds": list,
    "n_iterations": int,
    "params": list,
    "task_params": dict,
    "variants": dict,
    "workers": int,
    "threads_per_run": int,
    "device": str,
    "report": str,
}
REQUIRED = ("output", "configs", "tasks", "seeds")
RECORD_PROTOCOL: dict[str, Any] = {
    "n_eval_episodes": 1,
    "deterministic": False,
    "protocol": "physical",
    "episode_seeds": "fixed",
}
"""The evaluation settings, with their defaults, that every robustness record of a report must share
(``sb3_uacer.evaluation.report.check_protocols``)."""
Action = Literal["start", "restart", "resume", "skip"]


class StudyError(experiment.ConfigError):
    """A study that cannot run, reported with the study file, the key and what is allowed."""


@dataclass(frozen=True)
class Run:
    """One run of a study: the arguments of ``experiment.train`` and the folder they give."""

    config: Path
    task: str
    seed: int
    n_iterations: int
    params: tuple[str, ...]
    output: Path
    folder: Path
    device: str = "auto"

    @property
    def name(self) -> str:
        """``<task>/<label>/seed_<n>``: the run's folder inside the output folder."""
        return self.folder.relative_to(self.output).as_posix()

    def train_args(self, resume: bool) -> list[str]:
        """The ``python -m sb3_uacer`` arguments of the same run: logged, and recorded in command.txt."""
        args = ["train", "--config", str(self.config), "--env", self.task, "--seed", str(self.seed)]
        args += ["-n", str(self.n_iterations), "--log-folder", str(self.output), "--device", self.device]
        if self.params:
            args += ["-params", *self.params]
        return [*args, "--resume"] if resume else args


@dataclass(frozen=True)
class Study:
    """A checked study file: its runs and how to run them."""

    path: Path
    output: Path
    report: Path
    runs: tuple[Run, ...]
    workers: int | None = None
    threads_per_run: int | None = None
    device: str = "auto"

    def resources(
        self, workers: int | None = None, threads: int | None = None, ray: bool = False
    ) -> tuple[int, int]:
        """Runs at a time and threads per run: the arguments, else the study's, else the cores // workers
        (with Ray: 1 thread, and the cluster decides how many run at a time)."""
        workers = workers or self.workers or available_cores()
        default = 1 if ray else max(1, available_cores() // workers)
        return workers, threads or self.threads_per_run or default


@dataclass
class SweepResult:
    """What a sweep did: finished runs (this time or before), failures with their error, the report."""

    done: list[Run] = field(default_factory=list)
    skipped: list[Run] = field(default_factory=list)
    failed: dict[Run, str] = field(default_factory=dict)
    report: Report | None = None
    report_error: str | None = None


def available_cores() -> int:
    """The cores this process may use (its CPU affinity, which containers and schedulers restrict)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _items(path: Path, key: str, value: Any, kind: type, empty: bool = False) -> list[Any]:
    """``value`` checked as a list of ``kind`` (bools are not integers here), non-empty unless ``empty``."""
    if (
        not isinstance(value, list)
        or not (value or empty)
        or any(not isinstance(item, kind) or isinstance(item, bool) for item in value)
    ):
        what = "a list" if empty else "a non-empty list"
        raise StudyError(f"{path}: {key} must be {what} of {kind.__name__}, got {value!r}")
    return value


def _task(path: Path, key: str, name: Any) -> str:
    task = experiment.task_name(str(name))
    if task not in TASKS:
        raise StudyError(f"{path}: {key}: unknown task {name!r}; allowed: {', '.join(TASKS)}")
    return task


def _variants(path: Path, document: dict[str, Any]) -> dict[str | None, tuple[str, ...]]:
    """Each variant's overrides as ``key:value`` strings; ``{None: ()}`` when the study has none."""
    variants: dict[str | None, tuple[str, ...]] = {}
    for name, items in (document.get("variants") or {None: []}).items():
        if name is not None and (not isinstance(name, str) or not re.fullmatch(r"[\w.-]+", name)):
            raise StudyError(
                f"{path}: variants: a name must be letters, digits, '_', '.' or '-', got {name!r}"
            )
        items = [items] if isinstance(items, dict) else items
        if not isinstance(items, list):
            raise StudyError(f"{path}: variants: {name} must be a list of overrides, got {items!r}")
        params: list[str] = []
        for item in items:
            if isinstance(item, str):
                params.append(item)
            elif isinstance(item, dict) and all(isinstance(key, str) for key in item):
                params += [f"{key}:{value!r}" for key, value in item.items()]  # read back as Python literals
            else:
                raise StudyError(
                    f"{path}: variants: {name}: an override is a key:value string or a {{key: value}} "
                    f"mapping, got {item!r}"
                )
        variants[name] = tuple(params)
    return variants


def load_study(path: str | Path) -> Study:
    """Read and check the study file ``path`` and every run it names, before anything runs."""
    path = find_config(path)
    try:
        document = read_yaml(path)
    except OSError as error:
        raise StudyError(f"{path}: cannot read the study: {experiment.os_error_text(error)}") from None
    except yaml.YAMLError as error:
        raise StudyError(f"{path}: cannot read the study: {error}") from None
    if document is None:
        raise StudyError(
            f"{path}: the file is empty; expected a mapping of study keys ({', '.join(STUDY_KEYS)})"
        )
    if not isinstance(document, dict):
        raise StudyError(f"{path}: expected a mapping of study keys, got {type(document).__name__}")
    allowed = ", ".join(STUDY_KEYS)
    for key, value in document.items():
        if key not in STUDY_KEYS:
            raise StudyError(f"{path}: unknown key {key!r}; allowed: {allowed}")
        expected = STUDY_KEYS[key]
        if not isinstance(value, expected) or isinstance(value, bool):
            raise StudyError(f"{path}: {key} must be {expected.__name__}, got {value!r}")
    missing = [key for key in REQUIRED if key not in document]
    if missing:
        raise StudyError(f"{path}: missing key {missing[0]!r}; required: {', '.join(REQUIRED)}")
    for key in ("n_iterations", "workers", "threads_per_run"):
        if key in document and document[key] < 1:
            raise StudyError(f"{path}: {key} must be >= 1, got {document[key]}")

    configs = [find_config(config).absolute() for config in _items(path, "configs", document["configs"], str)]
    for config_file in configs:
        if not config_file.is_file():
            raise StudyError(
                f"{path}: configs: {config_file} does not exist (relative paths are relative to the "
                f"current folder, {Path.cwd()})"
            )
    tasks = [_task(path, "tasks", name) for name in _items(path, "tasks", document["tasks"], str)]
    seeds = _items(path, "seeds", document["seeds"], int)
    negative = [seed for seed in seeds if seed < 0]
    if negative:
        raise StudyError(
            f"{path}: seeds must be integers >= 0 (each names its runs' folders: seed_<n>), got {negative[0]}"
        )
    for key, values in (("tasks", tasks), ("seeds", seeds)):
        repeated = sorted({value for value in values if values.count(value) > 1})
        if repeated:
            raise StudyError(f"{path}: {key} names {repeated[0]!r} twice")
    params = _items(path, "params", document.get("params", []), str, empty=True)
    task_params: dict[str, list[str]] = {}
    for name, values in document.get("task_params", {}).items():
        task = _task(path, "task_params", name)
        if task not in tasks:
            raise StudyError(f"{path}: task_params: {name!r} is not in tasks ({', '.join(tasks)})")
        task_params[task] = _items(path, f"task_params: {name}", values, str, empty=True)

    variants = _variants(path, document)

    output = Path(document["output"]).absolute()
    report_dir = Path(document["report"]).absolute() if "report" in document else output / "report"
    try:  # that this machine has the GPU: run_command's check, of a local sweep (Ray's nodes may have one)
        device = experiment.check_device(document.get("device", "auto"), present=False)
    except experiment.ConfigError as error:
        raise StudyError(f"{path}: {error}") from None
    for key, folder in (("output", output), ("report", report_dir)):
        try:
            experiment.check_output_folder(folder)
        except experiment.ConfigError as error:
            raise StudyError(f"{path}: {key}: {error}") from None
    runs: list[Run] = []
    owners: dict[Path, str] = {}
    evaluations: list[tuple[str, dict[str, Any]]] = []  # the first run's
    for config_path in configs:
        for task in tasks:
            for variant, variant_params in variants.items():
                run_params = (*params, *task_params.get(task, []), *variant_params)
                try:
                    config = experiment.load_config(config_path, task, list(run_params))
                    if variant is not None and not any(
                        p.partition(":")[0] == "label" for p in variant_params
                    ):
                        run_params += (f"label:{config['label'] + '_' + variant!r}",)
                        config = experiment.load_config(config_path, task, list(run_params))
                except experiment.ConfigError as error:
                    raise StudyError(
                        f"{path}: {error}" + (f" (variant {variant})" if variant else "")
                    ) from None
                n_iterations = document.get("n_iterations", config["n_iterations"])
                owner = str(config_path) + (f" (variant {variant})" if variant else "")
                _check_evaluation(path, evaluations, f"{owner} [{task}]", config)
                for seed in seeds:
                    folder = experiment.run_folder(output, task, config, seed)
                    if folder in owners:
                        raise StudyError(
                            f"{path}: configs {owners[folder]} and {owner} both write {folder} "
                            "(the same config, or the same label: give one another `label`)"
                        )
                    owners[folder] = owner
                    runs.append(
                        Run(config_path, task, seed, n_iterations, run_params, output, folder, device)
                    )

    return Study(
        path,
        output,
        report_dir,
        tuple(runs),
        document.get("workers"),
        document.get("threads_per_run"),
        device,
    )


def _check_evaluation(
    path: Path, seen: list[tuple[str, dict[str, Any]]], owner: str, config: dict[str, Any]
) -> None:
    """Refuse a run that evaluates otherwise than the study's first (``RECORD_PROTOCOL``): the report
    would refuse to put their records in one table, after the training; ``seen`` holds the first."""
    settings = {key: config["evaluation"].get(key, default) for key, default in RECORD_PROTOCOL.items()}
    if not seen:
        seen.append((owner, settings))
    first, expected = seen[0]
    differences = [
        f"{key} {expected[key]!r} vs {settings[key]!r}" for key in settings if settings[key] != expected[key]
    ]
    if differences:
        raise StudyError(
            f"{path}: {first} and {owner} evaluate differently ({'; '.join(differences)}): the report "
            "puts robustness records of one evaluation protocol only in its tables; give every config "
            "the same evaluation settings, or run them in separate studies"
        )


def plan(run: Run) -> tuple[Action, int]:
    """What a sweep does with ``run`` now, and the iteration its checkpoint reached (0: none).

    A finished run's final models are its last checkpoint's, which reached ``n_iterations``: the
    same members in their zips (read from the zips' directories, so a copy that changes file times
    is still finished). Models of a shorter earlier budget, or lost after the checkpoint, make it
    resume (which saves them again).
    """
    latest = run.folder / "checkpoint" / LATEST
    if not latest.is_file():
        if not run.folder.exists():
            return "start", 0
        if not (run.folder / "protagonist.zip").is_file():  # killed before its first checkpoint
            return "restart", 0
        try:  # final models without a checkpoint: a finished run whose checkpoint/ was removed
            last = int(load_robustness_record(run.folder / "robustness.npz").iterations.max(initial=0))
        except (OSError, ValueError, KeyError):
            last = 0
        if last >= run.n_iterations:
            return "skip", last
        return "resume", 0  # fails, naming the missing checkpoint; the results stay
    try:
        checkpoint, state = latest_checkpoint(latest.parent)
        iteration, agents = int(state["iteration"]), list(state["models"])
    except (OSError, ValueError, KeyError, TypeError):
        return "resume", 0  # the resume fails and reports what is wrong; nothing is removed
    if iteration >= run.n_iterations and all(
        (final := zip_members(run.folder / f"{agent}.zip")) is not None
        and final == zip_members(checkpoint / f"{agent}.zip")
        for agent in agents
    ):
        return "skip", iteration
    return "resume", iteration


def thread_variables(threads: int) -> dict[str, str]:
    """The environment that caps the BLAS/OpenMP pools, which are sized when numpy and torch load."""
    return dict.fromkeys(THREAD_VARIABLES, str(threads))


def _one_line(error: BaseException) -> str:
    text = " ".join(f"{type(error).__name__}: {error}".split())
    return text if len(text) <= 300 else text[:297] + "..."


def _clear(folder: Path) -> None:
    """Empty a run folder that has no checkpoint, but keep its sweep.log: the earlier attempts' errors."""
    for entry in folder.iterdir():
        if entry.name == LOG_FILE:
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()


class RunStopped(BaseException):
    """A run's process got SIGTERM or SIGINT: raised in it so that it unwinds, writes why it stopped in
    its log and releases what it holds (a save in progress is discarded, the last checkpoint stays)."""


def _stop_run(signum: int, frame: object) -> None:
    for each in (signal.SIGTERM, signal.SIGINT):  # Ctrl-C reaches the run, then the sweep's terminate()
        signal.signal(each, _already_stopping)
    raise RunStopped(signal.Signals(signum).name)


def _already_stopping(signum: int, frame: object) -> None:
    """A second signal while the run unwinds: nothing to do (SIG_IGN would raise for one in flight)."""


def train_run(run: Run, threads: int) -> str | None:
    """Train ``run`` in this process with its output in its ``sweep.log``; None, or its error in a line.

    The process's torch threads and the command line's settings (``tune_process``) are set first.

    The plan is made again here, at run time, so a retried or late-scheduled run does what its folder
    now needs, and under the run's lock (:func:`experiment.run_lock`): a run that another process
    trains (a second sweep on the folder, a run left behind by a killed one) fails, untouched.
    """
    th.set_num_threads(threads)
    tune_process()
    try:
        with experiment.run_lock(run.folder):
            return _train_planned(run, threads)
    except experiment.RunInUse as error:
        return _one_line(error)


def _train_planned(run: Run, threads: int) -> str | None:
    action, iteration = plan(run)
    if action == "skip":
        return None
    if action == "restart":
        _clear(run.folder)
    run.folder.mkdir(parents=True, exist_ok=True)
    args = run.train_args(resume=action == "resume")
    argv = sys.argv
    with (run.folder / LOG_FILE).open("a") as log, redirect_stdout(log), redirect_stderr(log):
        when = time.strftime("%Y-%m-%d %H:%M:%S")
        print(f"=== {when} {action} at iteration {iteration}, {threads} threads: python -m sb3_uacer", end="")
        print(f" {shlex.join(args)}", flush=True)
        sys.argv = ["sb3_uacer", *args]  # train() records the equivalent command in command.txt
        try:
            try:
                experiment.train(
                    run.config,
                    run.task,
                    run.seed,
                    run.n_iterations,
                    run.output,
                    run.device,
                    list(run.params),
                    resume=action == "resume",
                    progress_bar=False,
                )
            except Exception as error:
                traceback.print_exc()
                return _one_line(error)
        except RunStopped as stop:  # also when it came while the traceback was printed
            print(f"=== {time.strftime('%Y-%m-%d %H:%M:%S')} stopped by {stop}", flush=True)
            raise
        finally:
            sys.argv = argv
        print(f"=== {time.strftime('%Y-%m-%d %H:%M:%S')} finished", flush=True)
    return None


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _stop_with_the_sweep() -> bool:
    """Have Linux send this run's process SIGTERM when the sweep's process dies; False if it already has.

    A sweep killed by SIGKILL (the out-of-memory killer, a lost job) cannot terminate its runs: they
    would train on, unseen, beside the next sweep's attempt at the same runs.
    """
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    parent = multiprocessing.parent_process()
    return parent is None or os.getppid() == parent.pid


def _pool_worker(run: Run, threads: int, results: Connection) -> None:
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, _stop_run)
    if not _stop_with_the_sweep():  # the sweep died while this process started
        return
    try:
        results.send(train_run(run, threads))
    except RunStopped as stop:
        results.send(f"the run's process was stopped by {stop}")
    results.close()


def _exit_message(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        name = signal.Signals(-exitcode).name
        return f"the run's process was killed by {name}" + (" (out of memory?)" if name == "SIGKILL" else "")
    return f"the run's process exited with code {exitcode} before reporting"


@contextmanager
def _environment(variables: dict[str, str]) -> Iterator[None]:
    """Set ``variables`` while a child process starts: it copies the environment then."""
    saved = {name: os.environ.get(name) for name in variables}
    os.environ.update(variables)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


class Progress:
    """Runs done / running / failed / skipped: a bar, and a line per run that ends."""

    def __init__(self, total: int, skipped: int) -> None:
        self.counts: Counter[str] = Counter(skipped=skipped)
        self.bar = tqdm(total=total, unit="run", desc="sweep", dynamic_ncols=True)
        self._show()

    def _show(self, refresh: bool = True) -> None:
        counts = self.counts
        self.bar.set_postfix_str(
            f"done {counts['done']}, running {counts['running']}, failed {counts['failed']}, "
            f"skipped {counts['skipped']}",
            refresh=refresh,
        )

    def started(self, run: Run) -> None:
        self.counts["running"] += 1
        self._show()

    def ended(self, run: Run, error: str | None) -> None:
        self.counts["running"] -= 1
        self.counts["failed" if error else "done"] += 1
        message = f"failed: {error} (log: {run.folder / LOG_FILE})" if error else "done"
        self.bar.write(f"{run.name}: {message}")
        self._show(refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def run_local(
    runs: list[Run],
    workers: int,
    threads: int,
    progress: Progress,
    worker: Callable[[Run, int, Connection], None] = _pool_worker,
) -> dict[Run, str | None]:
    """Each run in a fresh spawned process, ``workers`` at a time; returns each run's error or None.

    One process per run (rather than a pool that reuses them) keeps a crash, a leak or a kill to its
    own run: a process that dies without reporting (killed, out of memory) is a failed run.
    """
    context = multiprocessing.get_context("spawn")
    pending = list(reversed(runs))
    active: dict[int, tuple[multiprocessing.process.BaseProcess, Connection, Run]] = {}
    results: dict[Run, str | None] = {}
    try:
        while pending or active:
            while pending and len(active) < workers:
                run = pending.pop()
                receiver, sender = context.Pipe(duplex=False)
                process: multiprocessing.process.BaseProcess = context.Process(
                    target=worker, args=(run, threads, sender), name=run.name
                )
                with _environment(thread_variables(threads)):
                    process.start()
                sender.close()
                active[process.sentinel] = (process, receiver, run)
                progress.started(run)
            for sentinel in wait(list(active)):
                assert isinstance(sentinel, int)  # wait() gives back ready ones of the sentinels it got
                process, receiver, run = active.pop(sentinel)
                process.join()
                try:
                    error = receiver.recv()
                except EOFError:  # it died before it could report
                    error = _exit_message(process.exitcode)
                receiver.close()
                results[run] = error
                progress.ended(run, error)
    finally:
        with _signals_deferred():  # a second Ctrl-C must not leave a stuck run behind
            for process, _, _ in active.values():  # interrupted: the checkpoints stay for a resume
                process.terminate()
            for process, _, _ in active.values():
                process.join(STOP_SECONDS)
                if process.exitcode is None:  # still unwinding: stuck in a long native call
                    process.kill()
                    process.join()
    return results


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back in the main thread while the runs' processes are stopped."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {each: signal.signal(each, _already_stopping) for each in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for each, handler in previous.items():
            signal.signal(each, handler)


def import_ray() -> ModuleType:
    """Ray, which is an optional dependency, or an error that says how to install it."""
    try:
        import ray
    except ImportError:
        raise StudyError("--ray needs Ray: pip install 'sb3-uacer[ray]'") from None
    return ray


def run_ray(
    runs: list[Run], threads: int, gpus: float, address: str | None, progress: Progress
) -> dict[Run, str | None]:
    """Each run a Ray task on the cluster at ``address``; returns each run's error or None.

    A fresh worker process per run (``max_calls=1``) as in the local pool, and no retries: a run that
    failed is reported, and the next sweep resumes it.
    """
    ray = import_ray()
    started = not ray.is_initialized()
    if started:
        ray.init(address=address)
    variables = thread_variables(threads)
    if not gpus:
        variables["CUDA_VISIBLE_DEVICES"] = ""  # a run that holds no GPU must not use one
    task = ray.remote(max_calls=1, max_retries=0)(train_run).options(
        num_cpus=threads, num_gpus=gpus, runtime_env={"env_vars": variables}
    )
    pending: dict[Any, Run] = {}
    results: dict[Run, str | None] = {}
    try:
        for run in runs:
            pending[task.remote(run, threads)] = run
            progress.started(run)  # submitted: it may wait for the cluster's resources
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for reference in ready:
                run = pending.pop(reference)
                try:
                    error = ray.get(reference)
                except ray.exceptions.RayError as failure:  # the worker died, or the task was cancelled
                    error = _one_line(failure)
                results[run] = error
                progress.ended(run, error)
    finally:
        for reference in pending:  # interrupted: the checkpoints stay for a resume
            ray.cancel(reference, force=True)
        if started:
            ray.shutdown()
    return results


def write_report(study: Study, runs: list[Run]) -> Report:
    """The report over ``runs`` only (a tree of links), not over everything in the output folder.

    The output folder may also hold unfinished runs, failed ones and other studies' runs.
    """
    from sb3_uacer.evaluation.report import report  # here: the run processes need no matplotlib

    with tempfile.TemporaryDirectory(prefix="sweep-report-") as tree:
        for run in runs:
            link = Path(tree) / run.name
            link.parent.mkdir(parents=True, exist_ok=True)
            link.symlink_to(run.folder, target_is_directory=True)
        try:
            result = report(
                tree, study.report, title=f"Robustness report of {study.output} (study {study.path})"
            )
        except ValueError as error:  # results of different protocols: named by their folders, not the links
            raise ValueError(str(error).replace(tree, str(study.output))) from None
    result.notes = [note.replace(tree, str(study.output)) for note in result.notes]
    return result


def run_sweep(
    study: Study,
    workers: int | None = None,
    threads: int | None = None,
    ray: str | None = None,
    gpus_per_run: float = 0.0,
) -> SweepResult:
    """Run every unfinished run of ``study``, then write the report over its finished runs.

    :param ray: None runs on this machine; a string runs on Ray at that address ("": Ray's default)
    """
    if ray is not None:
        import_ray()  # before anything starts
    result = SweepResult()
    todo: list[Run] = []
    for run in study.runs:
        (result.skipped if plan(run)[0] == "skip" else todo).append(run)
    workers, threads = study.resources(workers, threads, ray=ray is not None)
    progress = Progress(len(todo), len(result.skipped))
    try:
        if not todo:
            outcomes = {}
        elif ray is None:
            outcomes = run_local(todo, workers, threads, progress)
        else:
            outcomes = run_ray(todo, threads, gpus_per_run, ray or None, progress)
    finally:
        progress.close()
    for run in todo:
        error = outcomes[run]
        if error is None:
            result.done.append(run)
        else:
            result.failed[run] = error
    finished = [run for run in study.runs if run not in result.failed]
    if finished:
        try:  # the runs are done: a report that cannot be written must not lose their summary
            result.report = write_report(study, finished)
        except ValueError as error:
            result.report_error = str(error)
        except OSError as error:
            result.report_error = experiment.os_error_text(error)
    return result


def print_plan(study: Study, resources: str) -> None:
    """What a sweep would do with each run, without training."""
    plans = [(run, *plan(run)) for run in study.runs]
    counts = Counter(action for _, action, _ in plans)
    print(
        f"{study.path}: {len(plans)} runs ({counts['start'] + counts['restart']} to start, "
        f"{counts['resume']} to resume, {counts['skip']} finished); {resources}"
    )
    notes = {
        "start": "",
        "restart": "no checkpoint: the folder is emptied (but for sweep.log) and the run starts again",
        "resume": "from iteration {iteration} of {n}",
        "skip": "finished (iteration {iteration})",
    }
    for run, action, iteration in plans:
        note = notes[action].format(iteration=iteration, n=run.n_iterations)
        print(f"  {action:8} {run.name}  {note}".rstrip())


def print_summary(study: Study, result: SweepResult) -> None:
    """Counts, a table of the failed runs (error and log), and where the report is."""
    print(f"{len(result.done)} done, {len(result.skipped)} skipped, {len(result.failed)} failed")
    if result.failed:
        print("\n| failed run | error | log |\n|---|---|---|")
        for run, error in result.failed.items():
            print(f"| {run.name} | {error.replace('|', '/')} | {run.folder / LOG_FILE} |")
        print()
    if result.report_error is not None:
        print(f"no report: {result.report_error}")
        return
    if result.report is None:
        print("no finished run: no report")
        return
    for note in result.report.notes:
        print(f"note: {note}")
    print(f"report: {len(result.report.files)} files in {study.report} (start with report.md)")


def _interrupt(signum: int, frame: object) -> None:
    """SIGTERM (a scheduler, ``kill``) as Ctrl-C: the runs' processes are stopped, not left orphaned."""
    raise KeyboardInterrupt


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-conf", "--config", dest="config", required=True, type=Path, help="the study file (YAML, see above)"
    )
    parser.add_argument(
        "--workers", type=experiment.at_least(1), default=None, help="runs at a time (overrides the study)"
    )
    parser.add_argument(
        "--threads-per-run",
        type=experiment.at_least(1),
        default=None,
        help="threads of each run (overrides the study)",
    )
    parser.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS",
        help="run on Ray: each run a task on the cluster at ADDRESS (default: RAY_ADDRESS, the latest "
        "cluster started here, or a new local one)",
    )
    parser.add_argument(
        "--gpus-per-run", type=float, default=0.0, help="with --ray: the GPUs each run holds (may be 0.5)"
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="print what each run would do (start, resume, skip) and stop"
    )
    parser.set_defaults(parser=parser)


def run_command(args: argparse.Namespace) -> int:
    """The ``sweep`` command; returns the exit status: 0, 1 when a run failed or the report could not be
    written, 130 when interrupted."""
    parser = args.parser
    if not (0 <= args.gpus_per_run < math.inf) or (args.gpus_per_run and args.ray is None):
        parser.error(
            f"--gpus-per-run must be a finite number >= 0, and needs --ray, got {args.gpus_per_run:g}"
        )
    try:
        study = load_study(args.config)
        if args.ray is None:  # the runs' device must be this machine's (on Ray: the nodes')
            try:
                experiment.check_device(study.device)
            except experiment.ConfigError as error:
                raise StudyError(f"{study.path}: {error}") from None
        else:
            import_ray()
    except experiment.ConfigError as error:
        parser.exit(2, f"error: {error}\n")
    workers, threads = study.resources(args.workers, args.threads_per_run, ray=args.ray is not None)
    if args.dry_run:
        if args.ray is None:
            print_plan(study, f"{workers} at a time, {threads} threads each")
        else:
            print_plan(study, f"on Ray, {threads} CPUs and {args.gpus_per_run:g} GPUs per run")
        return 0
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        result = run_sweep(study, workers, threads, args.ray, args.gpus_per_run)
    except KeyboardInterrupt:
        print("interrupted: the runs keep their checkpoints; run the sweep again to resume", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    print_summary(study, result)
    return 1 if result.failed or result.report_error is not None else 0


def main(argv: list[str] | None = None) -> int:
    """``sweep`` on its own; returns the exit status as ``run_command`` does."""
    parser = argparse.ArgumentParser(
        prog="python -m sb3_uacer sweep",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_arguments(parser)
    return run_command(parser.parse_args(argv))
