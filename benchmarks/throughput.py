"""Environment steps per second during ``learn()``: UACERSAC against SB3's SAC with as many critics.

Every configuration trains in the same process, round after round in turn, so that the ratios
compare code under the same machine load. Reported: the median steps/s over the rounds and
its ratio to SB3 SAC with the same number of critics.

    python benchmarks/throughput.py --threads 2 --rounds 5 --steps 200 --write benchmarks/throughput.md
    python benchmarks/throughput.py --threads 1 --ks 2 5 --precision fp32 bf16

``--precision`` lists UACERSAC's precisions to time; SB3's SAC is always fp32, the baseline of every
ratio. ``--train-only`` times single gradient steps (``train(1, batch_size)``) instead, interleaved
ten at a time across the configurations: on a VM whose host load drifts within a round, the
per-step medians and quartiles compare the code more steadily than env steps/s do. ``--malloc keep``
sets glibc's malloc as the command line does (``sb3_uacer.common.allocator``); the default leaves it as
a script that imports the package finds it.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from dataclasses import dataclass, field

import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_uacer import UACERSAC
from sb3_uacer.common.allocator import keep_freed_memory


@dataclass
class Config:
    name: str
    k: int
    algo: type[BaseAlgorithm]
    policy_kwargs: dict
    kwargs: dict = field(default_factory=dict)

    def build(self, env_id: str, batch_size: int, seed: int, device: str) -> BaseAlgorithm:
        return self.algo(
            "MlpPolicy",
            env_id,
            batch_size=batch_size,
            learning_starts=batch_size,
            seed=seed,
            device=device,
            policy_kwargs=dict(net_arch=[256, 256, 256], n_critics=self.k, **self.policy_kwargs),
            **self.kwargs,
        )


def configs(ks: list[int], precisions: list[str]) -> list[Config]:
    out = []
    for k in ks:
        out.append(Config(f"SB3 SAC n_critics={k}", k, SAC, {}))
        for precision in precisions:
            suffix = "" if precisions == ["fp32"] else f" {precision}"
            for diversity in (False, True):
                name = f"UACERSAC K={k}{suffix} diversity {'on' if diversity else 'off'}"
                out.append(Config(name, k, UACERSAC, {"diversity": diversity}, {"precision": precision}))
    return out


def cpu_model() -> str:
    """The CPU's model name and its bf16 flags, as lscpu shows them (the machine behind the figures)."""
    try:
        with open("/proc/cpuinfo") as handle:
            info = handle.read()
    except OSError:
        return platform.processor() or platform.machine()
    model = next((line.split(":", 1)[1].strip() for line in info.splitlines() if "model name" in line), "?")
    flags = next(
        (line.split(":", 1)[1].split() for line in info.splitlines() if line.startswith("flags")), []
    )
    wanted = [flag for flag in ("avx512f", "avx512_bf16", "amx_bf16", "amx_tile") if flag in flags]
    return f"{model} ({' '.join(wanted) or 'no avx512f/bf16/amx flags'})"


def synchronize(model: BaseAlgorithm) -> None:
    """Wait for ``model``'s queued GPU work: UACERSAC queues a step's kernels without a host sync, SB3's
    SAC syncs on every step (``.item()`` of its losses), so a CUDA timing must wait for both."""
    if model.device.type == "cuda":
        th.cuda.synchronize(model.device)


def time_env_steps(models: list[BaseAlgorithm], rounds: int, steps: int) -> list[list[float]]:
    """Per model, its env steps/s in each round of ``steps`` env steps of ``learn()``."""
    rates: list[list[float]] = [[] for _ in models]
    for round_ in range(rounds):
        for i, model in enumerate(models):
            synchronize(model)
            start = time.perf_counter()
            model.learn(steps, reset_num_timesteps=False)
            synchronize(model)
            rates[i].append(steps / (time.perf_counter() - start))
        print(f"round {round_ + 1}/{rounds} done", file=sys.stderr)
    return rates


def time_gradient_steps(
    models: list[BaseAlgorithm], rounds: int, steps: int, batch_size: int, block: int = 10
) -> list[list[float]]:
    """Per model, the milliseconds of each of ``rounds x steps`` gradient steps, ``block`` at a time in turn."""
    times: list[list[float]] = [[] for _ in models]
    for round_ in range(rounds):
        for first in range(0, steps, block):
            for i, model in enumerate(models):
                for _ in range(min(block, steps - first)):
                    synchronize(model)
                    start = time.perf_counter()
                    model.train(1, batch_size)
                    synchronize(model)
                    times[i].append(1000 * (time.perf_counter() - start))
        print(f"round {round_ + 1}/{rounds} done", file=sys.stderr)
    return times


def env_steps_rows(runs: list[Config], rates: list[list[float]]) -> list[str]:
    medians = [statistics.median(r) for r in rates]
    baseline = {config.k: medians[i] for i, config in enumerate(runs) if config.algo is SAC}
    rows = [
        "| configuration | env steps/s (median) | ms/step | ratio to SB3 SAC, same K |",
        "|---|---|---|---|",
    ]
    for config, median in zip(runs, medians, strict=True):
        rows.append(
            f"| {config.name} | {median:.1f} | {1000 / median:.1f} | {median / baseline[config.k]:.2f}x |"
        )
    return rows


def train_only_rows(runs: list[Config], times: list[list[float]]) -> list[str]:
    quartiles = [statistics.quantiles(t, n=4) for t in times]  # (p25, median, p75)
    baseline = {config.k: quartiles[i][1] for i, config in enumerate(runs) if config.algo is SAC}
    rows = [
        "| configuration | ms per gradient step (median) | p25-p75 | ratio to SB3 SAC, same K |",
        "|---|---|---|---|",
    ]
    for config, (p25, median, p75) in zip(runs, quartiles, strict=True):
        rows.append(
            f"| {config.name} | {median:.1f} | {p25:.1f}-{p75:.1f} | {baseline[config.k] / median:.2f}x |"
        )
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Pendulum-v1")
    parser.add_argument("--ks", type=int, nargs="+", default=[2, 5, 10])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=200, help="environment steps timed per round")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--precision", nargs="+", default=["fp32"], choices=["fp32", "bf16"])
    parser.add_argument("--train-only", action="store_true", help="time gradient steps alone (see above)")
    parser.add_argument("--write", help="write the Markdown table to this file")
    parser.add_argument(
        "--malloc",
        choices=["glibc", "keep"],
        default="glibc",
        help="glibc's defaults, or keep_freed_memory()",
    )
    args = parser.parse_args(argv)
    if args.malloc == "keep" and not keep_freed_memory():
        raise SystemExit("--malloc keep: not set (not glibc, or the environment sets glibc's malloc)")

    th.set_num_threads(args.threads)
    runs = configs(args.ks, args.precision)
    models = []
    for config in runs:
        model = config.build(args.env, args.batch_size, seed=0, device=args.device)
        model.learn(args.batch_size + 20)  # fill the buffer past learning_starts; warm up the kernels
        models.append(model)
    header = (
        f"env {args.env}, net 3 x 256, batch {args.batch_size}, {args.threads} torch threads, device "
        f"{args.device}, {args.rounds} rounds x {args.steps} {'gradient' if args.train_only else 'env'} "
        f"steps, malloc {args.malloc}, torch {th.__version__}, {cpu_model()}"
        + (f", GPU {th.cuda.get_device_name(args.device)}" if th.device(args.device).type == "cuda" else "")
    )
    if args.train_only:
        times = time_gradient_steps(models, args.rounds, args.steps, args.batch_size)
        lines = [header, "", *train_only_rows(runs, times)]
    else:
        lines = [header, "", *env_steps_rows(runs, time_env_steps(models, args.rounds, args.steps))]
    table = "\n".join(lines)
    print(table)
    if args.write:
        command = "python benchmarks/throughput.py " + " ".join(argv if argv is not None else sys.argv[1:])
        with open(args.write, "w") as handle:
            handle.write(f"# UACERSAC throughput\n\nCommand: `{command}`\n\n{table}\n")


if __name__ == "__main__":
    main()
