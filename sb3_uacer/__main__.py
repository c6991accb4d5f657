"""``python -m sb3_uacer``: the quick-start job, and the ``train`` / ``worst-case`` / ``report`` / ``sweep`` / ``video`` commands.

With no command (or only the options below) it trains UACER on QARL on the cheap adversarial Pendulum,
runs the robustness evaluation and writes the report; ``python -m sb3_uacer COMMAND -h`` describes each
command.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch as th
import yaml

from sb3_uacer import experiment, report, sweep, video
from sb3_uacer.common.files import write_atomic, zip_members
from sb3_uacer.common.process import tune_process
from sb3_uacer.envs import TASKS
from sb3_uacer.evaluation import RobustnessEvalCallback, worst_case

Command = Callable[[argparse.Namespace], int]
"""A command: its parsed arguments to its exit status."""
INTERRUPTIBLE = ("worst-case", "report")
"""The commands whose Ctrl-C is one line and exit status 130: each file they write is whole or not written."""
Arguments = Callable[[argparse.ArgumentParser], None]
"""What adds a command's arguments to its parser."""

QUICKSTART_CONFIG = {
    "Pendulum": {
        "method": "qarl",
        "algo": "uacer_sac",
        "label": "qarl_uacer",
        "n_iterations": 20,
        "episodes_per_agent": 1,
        "method_kwargs": {"performance_lower_bound": -400.0},
        "evaluation": {"every_iterations": 5, "n_eval_episodes": 1, "deterministic": False},
        "protagonist": {
            "learning_rate": 1e-3,
            "learning_starts": 200,
            "policy_kwargs": {"net_arch": [64, 64], "n_critics": 3},
        },
        "adversary": {
            "learning_rate": 1e-3,
            "learning_starts": 200,
            "ent_coef": "observation",
            "policy_kwargs": {"net_arch": [64, 64], "n_critics": 3},
        },
    }
}
"""UACER on QARL on the cheap adversarial Pendulum: small networks, 20 iterations of 1 episode per agent."""


_count = experiment.at_least(1)
"""Iterations, episodes, threads."""
_seed = experiment.at_least(0)
"""numpy's seeds."""


def _device(text: str) -> str:
    """An argparse type: ``auto`` or a torch device."""
    try:
        return experiment.check_device(text)
    except experiment.ConfigError as error:
        raise argparse.ArgumentTypeError(str(error).removeprefix("device ")) from None


def _iterations_argument(parser: argparse.ArgumentParser, *aliases: str, **kwargs: Any) -> None:
    """``-n/--n-iterations``: the one spelling of an iteration count in every command (``aliases``: older ones)."""
    parser.add_argument("-n", "--n-iterations", *aliases, dest="n_iterations", type=_count, **kwargs)


def _threads_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--threads",
        "--num-threads",
        dest="threads",
        type=_count,
        default=1,
        help="torch CPU threads (default 1, fastest for small networks; the zoo's --num-threads defaults "
        "to torch's own count)",
    )


def quickstart(args: argparse.Namespace) -> Path:
    """Train UACER on QARL on Pendulum, evaluate its robustness, write figures and tables; return the folder."""
    experiment.check_output_folder(args.out)  # a ConfigError before anything is written
    th.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    config = args.out / "config.yml"
    config.write_text(yaml.safe_dump(QUICKSTART_CONFIG, sort_keys=False))
    runs = args.out / "runs"
    folder = experiment.run_folder(runs, "Pendulum", experiment.load_config(config, "Pendulum"), args.seed)
    previous = args.out / ".previous-run"  # outside runs/, where the report looks
    shutil.rmtree(previous, ignore_errors=True)
    if folder.exists():
        print(f"replacing the previous quick-start run in {folder}")
        folder.rename(previous)
    start = time.perf_counter()
    try:
        trainer, _ = experiment.train(config, "Pendulum", args.seed, args.n_iterations, runs, args.device)
    except BaseException:  # the previous run comes back: a failed or interrupted one replaces nothing
        if previous.exists():
            shutil.rmtree(folder, ignore_errors=True)
            previous.rename(folder)
        raise
    shutil.rmtree(previous, ignore_errors=True)
    minutes = (time.perf_counter() - start) / 60
    written = report.main([str(runs), "-o", str(args.out / "report")])
    robustness = trainer.callbacks[0]
    assert isinstance(robustness, RobustnessEvalCallback)  # the first of experiment.train's callbacks
    record = robustness.record
    print(
        f"UACER on QARL, Pendulum, {trainer.iteration} iterations in {minutes:.1f} min: robustness "
        f"(mean return over the {record.returns.shape[1]}x{record.returns.shape[2]} mass x length grid) "
        + ", ".join(f"{value:.0f}" for value in record.robustness)
    )
    print(
        f"everything is in {args.out}: report {args.out / 'report' / 'report.md'} ({len(written.files)} files)"
    )
    return args.out


def _quickstart_command(args: argparse.Namespace) -> int:
    try:
        quickstart(args)
    except experiment.ConfigError as error:
        args.parser.exit(2, f"error: {error}\n")
    return 0


class _QuickStartOption(argparse.Action):
    """A quick-start option (stored as usual) that records its spelling in ``quick_start_options``: one
    given before a command would be dropped (the command's own defaults replace it), so it is refused."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        setattr(namespace, self.dest, values)
        namespace.quick_start_options = [*getattr(namespace, "quick_start_options", []), option_string]


def _add_train_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-conf",
        "--conf-file",
        "--config",
        dest="config",
        required=True,
        type=Path,
        help="the run's config, e.g. zoo_configs/adversarial/rarl_uacer.yml; as the zoo's -conf, one entry "
        "per env, but the entries are adversarial configs (method, protagonist, adversary, ...)",
    )
    parser.add_argument(
        "--env",
        required=True,
        help=f"the task: one of {', '.join(TASKS)}, its registered id (sb3_uacer/WalkerRun-v0) or its "
        "dm_control spelling (walker-run)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="the run's seed, which names its folder (default 0; the zoo's default, -1 for a random seed, "
        "is not accepted)",
    )
    _iterations_argument(
        parser, default=None, help="override the config's n_iterations (the zoo's -n counts timesteps)"
    )
    parser.add_argument(
        "-f",
        "--log-folder",
        default="logs",
        help="runs go to LOG_FOLDER/<task>/<label>/seed_<n>/ (the zoo's go to LOG_FOLDER/<algo>/<env>_<id>/)",
    )
    parser.add_argument("--device", default="auto", type=_device, help="cpu, cuda or auto")
    _threads_argument(parser)
    parser.add_argument(
        "-params",
        "--params",
        "--hyperparams",
        dest="params",
        nargs="+",
        default=[],
        metavar="KEY:VALUE",
        help="overrides of the config as the zoo's -params (values are Python literals: 1e-3, [64, 64], "
        "'text'; YAML flow syntax and bare words work too), but keys are the config's, dotted: "
        "protagonist.learning_rate:1e-3, not learning_rate:1e-3",
    )
    parser.add_argument("--resume", action="store_true", help="continue the run from its checkpoint")


def _train_command(args: argparse.Namespace) -> int:
    if args.seed < 0:
        args.parser.error(f"--seed must be >= 0, got {args.seed} (it names the run's folder: seed_<n>)")
    th.set_num_threads(args.threads)
    try:
        trainer, folder = experiment.train(
            args.config,
            args.env,
            args.seed,
            args.n_iterations,
            args.log_folder,
            args.device,
            args.params,
            args.resume,
        )
    except experiment.ConfigError as error:
        args.parser.exit(2, f"error: {error}\n")
    print(f"trained {trainer.iteration} iterations; run folder: {folder}")
    return 0


def _add_worst_case_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", type=Path, help="a run folder written by `train` (with config.json)")
    _iterations_argument(
        parser, "-M", "--iterations", default=10, help="adversary training iterations (M; default 10)"
    )
    parser.add_argument(
        "--episodes-per-iteration",
        type=_count,
        default=5,
        help="adversary training episodes per iteration (default 5)",
    )
    parser.add_argument(
        "--eval-episodes",
        type=_count,
        default=20,
        help="evaluation episodes against the adversary (default 20)",
    )
    parser.add_argument(
        "--adversary",
        choices=["paper", "run"],
        default="paper",
        help="paper: one plain SAC attacker with the paper's shared settings for every method (default); "
        "run: a fresh agent with the run's own adversary settings (comparable within one method only)",
    )
    parser.add_argument(
        "--deterministic",
        action="store_true",
        help="evaluate with the policies' means (default: sample, as the reference evaluation)",
    )
    parser.add_argument("--seed", type=_seed, default=None, help="evaluation seed (default: the run's seed)")
    parser.add_argument("--device", default="auto", type=_device, help="cpu, cuda or auto")
    _threads_argument(parser)


def _worst_case_command(args: argparse.Namespace) -> int:
    th.set_num_threads(args.threads)
    try:
        meta, protagonist, _ = video.load_run(args.run_dir, adversary=False, device=args.device)
        experiment.check_output_folder(args.run_dir)  # before the attack: worst_case.json goes there
    except (FileNotFoundError, ValueError) as error:  # ValueError: a broken run folder (a ConfigError too)
        args.parser.exit(2, f"error: {error}\n")
    config = meta["config"]
    seed = meta["seed"] if args.seed is None else args.seed
    make_adversary, attacker = None, None
    if args.adversary == "run":
        make_adversary = experiment.worst_case_adversary(config, seed, args.device)
        attacker = (experiment.algo_path(config), experiment.worst_case_adversary_settings(config))
    result, _ = worst_case.worst_case_evaluation(
        protagonist,
        experiment.task_env(meta["task"], config),
        args.n_iterations,
        args.episodes_per_iteration,
        args.eval_episodes,
        make_adversary=make_adversary,
        seed=seed,
        deterministic=args.deterministic,
        device=args.device,
        attacker=attacker,
    )
    attacked = zip_members(args.run_dir / "protagonist.zip")  # the report checks it is still the run's
    payload = {**result.to_dict(), "protagonist_zip_members": attacked}
    write_atomic(args.run_dir / "worst_case.json", json.dumps(payload, indent=2) + "\n")
    print(
        f"worst-case return {result.mean_return:.1f} +/- {result.std_return:.1f}: {args.run_dir / 'worst_case.json'}"
    )
    return 0


SEED_FOLDER = re.compile(r"seed_(0|[1-9][0-9]*)")
"""A seed folder's name as the report reads it: no leading zeros."""


def _runs_folder_above(runs_dir: Path) -> Path | None:
    """The folder that ``runs_dir`` lies in, if it holds no ``<task>/<method>/seed_<n>/`` but is itself a
    task, method or seed folder of one (seed_<n> folders, or robustness.npz, at the level that says so)."""

    def seeds(pattern: str) -> bool:
        return any(SEED_FOLDER.fullmatch(path.name) and path.is_dir() for path in runs_dir.glob(pattern))

    if seeds("*/*/seed_*"):
        return None
    if SEED_FOLDER.fullmatch(runs_dir.absolute().name) or (runs_dir / "robustness.npz").is_file():
        levels = 3
    elif seeds("seed_*"):
        levels = 2
    elif seeds("*/seed_*"):
        levels = 1
    else:
        return None
    given = Path(os.path.normpath(runs_dir))  # as typed where it is deep enough: logs/Pendulum -> logs
    return (given if len(given.parts) > levels else given.absolute()).parents[levels - 1]


def _report_command(args: argparse.Namespace) -> int:
    if args.runs_dir.is_dir():  # else report.run_command says so
        above = _runs_folder_above(args.runs_dir)
        if above is not None:
            args.parser.exit(
                2, f"error: RUNS_DIR must hold <task>/<method>/seed_<n>/; did you mean {above}?\n"
            )
        try:
            experiment.check_output_folder(args.out_dir or args.runs_dir / "report")
        except experiment.ConfigError as error:
            args.parser.exit(2, f"error: -o/--out-dir: {error}\n")
    report.run_command(args)
    return 0


def _video_command(args: argparse.Namespace) -> int:
    video.run_command(args)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``python -m sb3_uacer``: the quick-start options and one sub-parser per command."""
    parser = argparse.ArgumentParser(prog="python -m sb3_uacer", description=__doc__)
    quick = parser.add_argument_group("the quick-start job (no command)")
    quick.add_argument(
        "-n",
        "--n-iterations",
        "--iterations",
        dest="n_iterations",
        type=_count,
        default=20,
        action=_QuickStartOption,
        help="(default 20)",
    )
    quick.add_argument("--seed", type=_seed, default=0, action=_QuickStartOption)
    quick.add_argument(
        "--threads",
        type=_count,
        default=1,
        action=_QuickStartOption,
        help="torch CPU threads (1 is fastest for small nets)",
    )
    quick.add_argument(
        "--device", default="auto", type=_device, action=_QuickStartOption, help="cpu, cuda or auto"
    )
    quick.add_argument(
        "--out",
        type=Path,
        default=Path("runs/quickstart"),
        action=_QuickStartOption,
        help="the folder for everything",
    )
    parser.set_defaults(run=_quickstart_command, parser=parser, quick_start_options=[])
    commands = parser.add_subparsers(title="commands", metavar="COMMAND", dest="command")

    def command(
        name: str, summary: str, description: str | None, run: Command, add_arguments: Arguments
    ) -> None:
        sub = commands.add_parser(
            name, help=summary, description=description, formatter_class=argparse.RawDescriptionHelpFormatter
        )
        add_arguments(sub)
        sub.set_defaults(run=run, parser=sub)

    command(
        "train", "one run of a config on a task", experiment.__doc__, _train_command, _add_train_arguments
    )
    command(
        "worst-case",
        "train a fresh adversary against a run's protagonist and report its return",
        f"{worst_case.__doc__}\nThe protocol is written with the result (worst_case.json).",
        _worst_case_command,
        _add_worst_case_arguments,
    )
    command(
        "report",
        "a folder of runs to the paper's figures and tables",
        report.__doc__,
        _report_command,
        report.add_arguments,
    )
    command(
        "sweep",
        "every run of a study file, in parallel, then the report",
        sweep.__doc__,
        sweep.run_command,
        sweep.add_arguments,
    )
    command(
        "video",
        "render a run's protagonist against its adversary to MP4 (or GIF)",
        video.__doc__,
        _video_command,
        video.add_arguments,
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    """The console script ``sb3-uacer``: returns the exit status (0 on success)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is not None and args.quick_start_options:
        option = args.quick_start_options[0]
        where = (
            f"put it after {args.command}"
            if option in args.parser._option_string_actions  # the command's own spelling
            else f"{args.command} has no {option} (python -m sb3_uacer {args.command} -h)"
        )
        parser.exit(2, f"error: {option} before the command applies to the quick start only: {where}\n")
    try:
        tune_process()
    except ValueError as error:  # a bad SB3_UACER_MALLOC
        parser.exit(2, f"error: {error}\n")
    try:
        return args.run(args)
    except OSError as error:  # a folder that cannot be written after all, a full disk: not a traceback
        command_parser: argparse.ArgumentParser = args.parser
        command_parser.exit(2, f"error: {experiment.os_error_text(error)}\n")
    except KeyboardInterrupt:
        if args.command not in INTERRUPTIBLE:  # the quick start and train unwind their runs themselves
            raise
        print(
            f"interrupted: {args.command} stopped (a file it writes is whole or not written)", file=sys.stderr
        )
        return 130


if __name__ == "__main__":
    sys.exit(main())
