"""How far the adversaries of the learning tests push the frozen protagonist below its zero-force return.

Runs exactly the training and evaluation functions of ``tests/adversarial/test_adversarial_learning.py``
(RARL and QARL with UACER agents on Pendulum) for more seeds, so that the tests' margins are set
from measured spreads rather than one lucky seed; it also trains a worst-case adversary (a fresh
UACERSAC with the same settings, for ``--worst-case-episodes`` episodes, by default the test's
``WORST_CASE_EPISODES``) against RARL's frozen protagonist. Each (method, seed) run is its own
process with one torch thread.

    python benchmarks/adversary_margin.py --seeds 0 1 2 3 4 --workers 2 --write benchmarks/adversary_margin.md
    python benchmarks/adversary_margin.py --methods rarl --workers 1
"""

from __future__ import annotations

import argparse
import importlib.util
import multiprocessing
import sys
import time
from pathlib import Path
from types import ModuleType

import numpy as np

TESTS = Path(__file__).resolve().parent.parent / "tests" / "adversarial" / "test_adversarial_learning.py"


def learning_tests() -> ModuleType:
    spec = importlib.util.spec_from_file_location("test_adversarial_learning", TESTS)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run(job: tuple[str, int, int]) -> dict:
    method, seed, worst_case_episodes = job
    import torch as th

    th.set_num_threads(1)
    tests = learning_tests()
    start = time.perf_counter()
    if method == "rarl":
        protagonist, adversary = tests.train_rarl(seed)
        task = "Pendulum"
    else:
        protagonist, adversary, _ = tests.train_qarl(seed)
        task = tests.temperature_pendulum
    seconds = time.perf_counter() - start
    result = {
        "method": method,
        "seed": seed,
        "zero_force": tests.mean_return(protagonist, task, None),
        "pushed": tests.mean_return(protagonist, task, adversary),
        "random": tests.random_return(task, adversary),
        "train_seconds": seconds,
    }
    if method == "rarl":
        start = time.perf_counter()
        result["worst_case"] = tests.worst_case_return(protagonist, seed, worst_case_episodes)
        result["worst_case_seconds"] = time.perf_counter() - start
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--methods", nargs="+", choices=["rarl", "qarl"], default=["rarl", "qarl"])
    parser.add_argument(
        "--worst-case-episodes",
        type=int,
        help="the worst-case adversary's training episodes (default: the test's WORST_CASE_EPISODES)",
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--write", help="write the Markdown results to this file")
    args = parser.parse_args(argv)

    if args.worst_case_episodes is None:
        args.worst_case_episodes = learning_tests().WORST_CASE_EPISODES
    jobs = [(method, seed, args.worst_case_episodes) for seed in args.seeds for method in args.methods]
    wall = time.perf_counter()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        results = pool.map(run, jobs, chunksize=1)
    wall = time.perf_counter() - wall

    lines = [
        "| method | seed | zero force | vs trained adversary | margin | vs worst case | worst-case margin "
        "| random vs adversary | train s | worst-case s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        worst = r.get("worst_case")
        worst_cells = "| - | - " if worst is None else f"| {worst:.0f} | {r['zero_force'] - worst:.0f} "
        worst_seconds = f"{r['worst_case_seconds']:.0f}" if "worst_case_seconds" in r else "-"
        lines.append(
            f"| {r['method']} | {r['seed']} | {r['zero_force']:.0f} | {r['pushed']:.0f} | "
            f"{r['zero_force'] - r['pushed']:.0f} {worst_cells}| {r['random']:.0f} | {r['train_seconds']:.0f} | {worst_seconds} |"
        )
    summary = []
    for method in args.methods:
        margins = [r["zero_force"] - r["pushed"] for r in results if r["method"] == method]
        summary.append(f"- {method}: margin min {min(margins):.0f}, median {np.median(margins):.0f}")
    worst_margins = [r["zero_force"] - r["worst_case"] for r in results if "worst_case" in r]
    if worst_margins:
        summary.append(
            f"- worst case (rarl, {args.worst_case_episodes} episodes): margin min {min(worst_margins):.0f}, "
            f"median {np.median(worst_margins):.0f}"
        )
    table = "\n".join([*lines, "", *summary])
    print(table)
    if args.write:
        command = "python benchmarks/adversary_margin.py " + " ".join(
            argv if argv is not None else sys.argv[1:]
        )
        with open(args.write, "w") as handle:
            handle.write(
                "# Adversary margins of the learning tests (Pendulum, UACER agents)\n\n"
                f"Command: `{command}` (wall clock {wall / 60:.0f} min, {args.workers} processes of 1 thread)\n\n"
                "Returns: mean of 5 deterministic episodes of 200 steps (evaluation seed 100). Margin: the "
                "zero-force return minus the return against the adversary.\n\n"
                f"{table}\n"
            )


if __name__ == "__main__":
    main()
