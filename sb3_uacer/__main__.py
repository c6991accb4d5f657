"""``python -m sb3_uacer``: the quick-start job, and the ``train`` / ``worst-case`` / ``report`` / ``sweep`` / ``video`` commands.

With no command (or only the options below) it trains UACER on QARL on the cheap adversarial Pendulum,
runs the robustness evaluation and writes the report; ``python -m sb3_uacer COMMAND -h`` describes each
command.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch as th
import yaml

from sb3_uacer import experiment, report, sweep, video
from sb3_uacer.common.allocator import keep_freed_memory
from sb3_uacer.common.files import write_atomic
from sb3_uacer.envs import TASKS
from sb3_uacer.evaluation import RobustnessEvalCallback, worst_case

Command = Callable[[argparse.Namespace], int]
"""A command: its parsed arguments to its exit status."""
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


def _at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = minimum - 1
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text!r}")
        return value

    return parse


_count = _at_least(1)
"""Iterations, episodes, threads."""
_seed = _at_least(0)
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
    quickstart(args)
    return 0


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
    parser.add_argument("--episodes-per-iteration", type=_count, default=5)
    parser.add_argument("--eval-episodes", type=_count, default=20)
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
    except FileNotFoundError as error:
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
    write_atomic(args.run_dir / "worst_case.json", json.dumps(result.to_dict(), indent=2) + "\n")
    print(
        f"worst-case return {result.mean_return:.1f} +/- {result.std_return:.1f}: {args.run_dir / 'worst_case.json'}"
    )
    return 0


def _report_command(args: argparse.Namespace) -> int:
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
        help="(default 20)",
    )
    quick.add_argument("--seed", type=_seed, default=0)
    quick.add_argument(
        "--threads", type=_count, default=1, help="torch CPU threads (1 is fastest for small nets)"
    )
    quick.add_argument("--device", default="auto", type=_device, help="cpu, cuda or auto")
    quick.add_argument("--out", type=Path, default=Path("runs/quickstart"), help="the folder for everything")
    parser.set_defaults(run=_quickstart_command, parser=parser)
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
    try:
        keep_freed_memory()
    except ValueError as error:  # a bad SB3_UACER_MALLOC
        parser.exit(2, f"error: {error}\n")
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
