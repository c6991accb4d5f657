"""The returns behind the threshold of ``tests/uacer_sac/test_learning.py``, for more seeds.

Runs exactly that test's ``train`` and ``evaluate`` (UACERSAC, K = 3, 2 x 64, 4000 Pendulum steps, 5
deterministic episodes) for each seed, each in its own process with one torch thread, and the test's
random policy on the same episodes.

    python benchmarks/learning_threshold.py --seeds 0 1 2 3 4 --workers 2 --write benchmarks/learning_threshold.md
"""

from __future__ import annotations

import argparse
import importlib.util
import multiprocessing
import time
from pathlib import Path
from types import ModuleType

import numpy as np
from throughput import cpu_model

TESTS = Path(__file__).resolve().parent.parent / "tests" / "uacer_sac" / "test_learning.py"


def learning_test() -> ModuleType:
    spec = importlib.util.spec_from_file_location("test_learning", TESTS)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run(seed: int) -> tuple[int, float, float]:
    """(seed, the trained model's mean return, the training seconds)."""
    import torch as th

    th.set_num_threads(1)
    test = learning_test()
    start = time.perf_counter()
    model = test.train(seed)
    seconds = time.perf_counter() - start
    return seed, test.evaluate(model), seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--write", type=Path, default=None, help="write the Markdown results to this file")
    args = parser.parse_args()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        results = sorted(pool.map(run, args.seeds))
    random_return = learning_test().evaluate(learning_test().RandomPolicy())
    returns = np.array([value for _, value, _ in results])
    lines = [
        "# The learning test's threshold: UACERSAC on Pendulum, 4000 steps",
        "",
        f"Command: `python benchmarks/learning_threshold.py --seeds {' '.join(map(str, args.seeds))} "
        f"--workers {args.workers}`; {cpu_model()}, one torch thread per run.",
        "",
        "| seed | mean return (5 deterministic episodes) | train seconds |",
        "|---|---|---|",
        *(f"| {seed} | {value:.1f} | {seconds:.0f} |" for seed, value, seconds in results),
        "",
        f"Random policy on the same episodes: {random_return:.1f}. Over the seeds: min {returns.min():.1f}, "
        f"median {np.median(returns):.1f}, max {returns.max():.1f}.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    if args.write is not None:
        args.write.write_text(text)


if __name__ == "__main__":
    main()
