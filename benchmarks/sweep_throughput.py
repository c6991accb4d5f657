"""Cost of a robustness sweep per episode step: one env after another vs episodes in lockstep.

The protagonist is the paper's 3 x 256 actor (UACERSAC, untrained: the cost does not depend on the
weights); the sweep is the first row of each task's grid (11 points, one episode each, the task's
horizon), as ``RobustnessEvalCallback`` runs it with ``n_envs`` copies of the eval env. The variants
are interleaved within each round; the table reports medians over rounds and the resident memory each
extra copy of the env adds.

    python benchmarks/sweep_throughput.py --threads 1 --rounds 3
"""

from __future__ import annotations

import argparse
import copy
import os
import statistics
import time

import torch as th
from throughput import cpu_model

from sb3_uacer import UACERSAC
from sb3_uacer.envs import ProtagonistView, RobustnessGrid, robustness_grid
from sb3_uacer.evaluation import evaluate_robustness

PAPER_TASKS = ["CartpoleSwingupSparse", "WalkerRun", "HopperHop", "CheetahRun"]


def resident_mb() -> float:
    """This process's resident memory (Linux ``/proc/self/statm``)."""
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def measure(task: str, n_envs: list[int], rounds: int) -> tuple[dict[int, list[float]], float, int]:
    """ms per episode step of each ``n_envs`` in each round, MB per extra env copy, and the steps per sweep."""
    env = ProtagonistView(task)
    model = UACERSAC("MlpPolicy", env, policy_kwargs=dict(net_arch=[256, 256, 256]), device="cpu", seed=0)
    full = robustness_grid(task)
    grid = RobustnessGrid(full.rows, full.row_values[:1], full.columns, full.column_values)
    before = resident_mb()
    envs = [env, *(copy.deepcopy(env) for _ in range(max(n_envs) - 1))]
    per_copy = (resident_mb() - before) / max(max(n_envs) - 1, 1)
    steps = grid.shape[0] * grid.shape[1] * env.shared_env.horizon
    times: dict[int, list[float]] = {n: [] for n in n_envs}
    for _ in range(rounds):
        for n in n_envs:
            start = time.perf_counter()
            evaluate_robustness(model, envs[:n], grid)
            times[n].append((time.perf_counter() - start) / steps * 1e3)
    return times, per_copy, steps


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=[*PAPER_TASKS, "Pendulum"])
    parser.add_argument("--n-envs", type=int, nargs="+", default=[1, 11], help="env copies to compare")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (a sweep of the study uses 1)")
    args = parser.parse_args(argv)
    th.set_num_threads(args.threads)
    print(f"torch {th.__version__}, {args.threads} thread(s), {cpu_model()}, {args.rounds} rounds\n")
    columns = " | ".join(f"n_envs = {n}: ms/step" for n in args.n_envs)
    print(f"| task | steps per sweep | {columns} | speed-up | MB per extra copy |")
    print("|---|---|" + "---|" * len(args.n_envs) + "---|---|")
    for task in args.tasks:
        times, per_copy, steps = measure(task, args.n_envs, args.rounds)
        medians = [statistics.median(times[n]) for n in args.n_envs]
        cells = " | ".join(f"{ms:.3f}" for ms in medians)
        print(
            f"| {task} | {steps:,} | {cells} | {medians[0] / medians[-1]:.2f}x | {per_copy:.1f} |", flush=True
        )


if __name__ == "__main__":
    main()
