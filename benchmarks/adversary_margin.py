"""How far the adversaries of the learning tests push the frozen protagonist below its zero-force return.

Runs exactly the training and evaluation functions of ``tests/adversarial/test_adversarial_learning.py``
(RARL and QARL with UACER agents on Pendulum) for more seeds, so that the tests' margins are set
from measured spreads rather than one lucky seed; it also trains a worst-case adversary (a fresh
UACERSAC with the same settings, 5 episodes) against RARL's frozen protagonist. Each (method,
seed) run is its own process with one torch thread.

    python benchmarks/adversary_margin.py --seeds 0 1 2 3 4 --workers 2 --write benchmarks/adversary_margin.md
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

WORST_CASE_EPISODES = 5
TESTS = Path(__file__).resolve().parent.parent / "tests" / "adversarial" / "test_adversarial_learning.py"


def learning_tests() -> ModuleType:
    spec = importlib.util.spec_from_file_location("test_adversarial_learning", TESTS)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def worst_case_return(tests: ModuleType, protagonist: object, seed: int) -> float:
    from sb3_uacer import UACERSAC
    from sb3_uacer.evaluation.worst_case import worst_case_evaluation

    result, _ = worst_case_evaluation(
        protagonist,
        "Pendulum",
        n_iterations=WORST_CASE_EPISODES,
        episodes_per_iteration=1,
        n_eval_episodes=tests.EVAL_EPISODES,
        make_adversary=lambda env: UACERSAC("MlpPolicy", env, seed=seed + 200, **tests.SETTINGS),
        seed=tests.EVAL_SEED,
        deterministic=True,  # as the zero-force evaluation
    )
    return result.mean_return


def run(job: tuple[str, int]) -> dict:
    method, seed = job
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
        result["worst_case"] = worst_case_return(tests, protagonist, seed)
        result["worst_case_seconds"] = time.perf_counter() - start
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--write", help="write the Markdown results to this file")
    args = parser.parse_args(argv)

    jobs = [(method, seed) for seed in args.seeds for method in ("rarl", "qarl")]
    wall = time.perf_counter()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        results = pool.map(run, jobs, chunksize=1)
    wall = time.perf_counter() - wall

    lines = [
        "| method | seed | zero force | vs trained adversary | margin | vs worst case | worst-case margin "
        "| random vs adversary | train s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        worst = r.get("worst_case")
        worst_cells = "| - | - " if worst is None else f"| {worst:.0f} | {r['zero_force'] - worst:.0f} "
        lines.append(
            f"| {r['method']} | {r['seed']} | {r['zero_force']:.0f} | {r['pushed']:.0f} | "
            f"{r['zero_force'] - r['pushed']:.0f} {worst_cells}| {r['random']:.0f} | {r['train_seconds']:.0f} |"
        )
    summary = []
    for method in ("rarl", "qarl"):
        margins = [r["zero_force"] - r["pushed"] for r in results if r["method"] == method]
        summary.append(f"- {method}: margin min {min(margins):.0f}, median {np.median(margins):.0f}")
    worst_margins = [r["zero_force"] - r["worst_case"] for r in results if "worst_case" in r]
    summary.append(
        f"- worst case (rarl): margin min {min(worst_margins):.0f}, median {np.median(worst_margins):.0f}"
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
