"""``python -m sb3_uacer``: the quick-start job, and the ``train`` / ``worst-case`` / ``report`` / ``sweep`` commands.

With no command (or only options) it trains UACER on QARL on the cheap adversarial Pendulum, runs the
robustness evaluation and writes the report; see ``python -m sb3_uacer train -h`` for runs from
``zoo_configs/adversarial/*.yml`` and ``python -m sb3_uacer sweep -h`` for studies of many runs.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import torch as th
import yaml

from sb3_uacer import experiment, report, sweep
from sb3_uacer.envs import TASKS
from sb3_uacer.evaluation import worst_case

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


def quickstart(argv: list[str] | None = None) -> Path:
    """Train UACER on QARL on Pendulum, evaluate its robustness, write figures and tables; return the folder."""
    parser = argparse.ArgumentParser(prog="python -m sb3_uacer", description=__doc__)
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--threads", type=int, default=1, help="torch CPU threads (1 is fastest for small nets)"
    )
    parser.add_argument("--device", default="auto", help="cpu, cuda or auto")
    parser.add_argument("--out", type=Path, default=Path("runs/quickstart"), help="the folder for everything")
    args = parser.parse_args(argv)
    th.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    config = args.out / "config.yml"
    config.write_text(yaml.safe_dump(QUICKSTART_CONFIG, sort_keys=False))
    runs = args.out / "runs"
    previous = experiment.run_folder(runs, "Pendulum", experiment.load_config(config, "Pendulum"), args.seed)
    if previous.exists():
        print(f"replacing the previous quick-start run in {previous}")
        shutil.rmtree(previous)
    start = time.perf_counter()
    trainer, _ = experiment.train(config, "Pendulum", args.seed, args.iterations, runs, args.device)
    minutes = (time.perf_counter() - start) / 60
    written = report.main([str(runs), "-o", str(args.out / "report")])
    record = trainer.callbacks[0].record
    print(
        f"UACER on QARL, Pendulum, {trainer.iteration} iterations in {minutes:.1f} min: robustness "
        f"(mean return over the {record.returns.shape[1]}x{record.returns.shape[2]} mass x length grid) "
        + ", ".join(f"{value:.0f}" for value in record.robustness)
    )
    print(
        f"everything is in {args.out}: report {args.out / 'report' / 'report.md'} ({len(written.files)} files)"
    )
    return args.out


def train_command(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m sb3_uacer train",
        description=experiment.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--config", required=True, type=Path, help="e.g. zoo_configs/adversarial/rarl_uacer.yml"
    )
    parser.add_argument("--env", required=True, help=f"task: one of {', '.join(TASKS)}")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "-n", "--n-iterations", type=int, default=None, help="override the config's n_iterations"
    )
    parser.add_argument("--log-folder", default="logs")
    parser.add_argument("--device", default="auto", help="cpu, cuda or auto")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument(
        "-params", "--params", nargs="+", default=[], help="key:value overrides (dotted keys)"
    )
    parser.add_argument("--resume", action="store_true", help="continue the run from its checkpoint")
    args = parser.parse_args(argv)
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
        parser.exit(2, f"error: {error}\n")
    print(f"trained {trainer.iteration} iterations; run folder: {folder}")


def worst_case_command(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m sb3_uacer worst-case",
        description=f"{worst_case.__doc__}\nThe adversary is a fresh agent with the run's adversary settings "
        "(experiment.worst_case_adversary).",
    )
    parser.add_argument("run_dir", type=Path, help="a run folder written by `train` (with config.json)")
    parser.add_argument("-M", "--iterations", type=int, default=10, help="adversary training iterations (M)")
    parser.add_argument("--episodes-per-iteration", type=int, default=5)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    th.set_num_threads(args.threads)
    meta = json.loads((args.run_dir / "config.json").read_text())
    config = meta["config"]
    protagonist = experiment.ALGOS[config["algo"]].load(args.run_dir / "protagonist.zip")
    result, _ = worst_case.worst_case_evaluation(
        protagonist,
        experiment.task_env(meta["task"], config),
        args.iterations,
        args.episodes_per_iteration,
        args.eval_episodes,
        make_adversary=experiment.worst_case_adversary(config, meta["seed"]),
        seed=meta["seed"],
    )
    (args.run_dir / "worst_case.json").write_text(json.dumps(result.to_dict(), indent=2) + "\n")
    print(
        f"worst-case return {result.mean_return:.1f} +/- {result.std_return:.1f}: {args.run_dir / 'worst_case.json'}"
    )


def sweep_command(argv: list[str]) -> None:
    """``sweep``: exits with status 1 when a run failed, so that scripts and schedulers notice."""
    status = sweep.main(argv)
    if status:
        sys.exit(status)


def main(argv: list[str] | None = None) -> Path | None:
    argv = sys.argv[1:] if argv is None else argv
    commands = {
        "train": train_command,
        "worst-case": worst_case_command,
        "report": report.main,
        "sweep": sweep_command,
    }
    if argv and argv[0] in commands:
        commands[argv[0]](argv[1:])
        return None
    return quickstart(argv)


if __name__ == "__main__":
    main()
