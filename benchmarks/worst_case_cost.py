"""Wall-clock cost of the default worst-case evaluation on cartpole at the paper's network size.

    python benchmarks/worst_case_cost.py --iterations 10 --threads 1

The protagonist is QARL + UACER's (``zoo_configs/adversarial/qarl_uacer.yml``, 3 x 256, K = 5) on
CartpoleSwingupSparse, untrained: the cost does not depend on what it learned. The attacker is the
default one (``sb3_uacer.evaluation.worst_case.PAPER_ADVERSARY``: SAC, 3 x 256, batch 256, updates
from 3000 transitions, one gradient step per 3 env steps), trained for M iterations x 5 episodes x
500 steps, then 20 evaluation episodes. Results: benchmarks/worst_case_cost.md.
"""

from __future__ import annotations

import argparse
import time

import torch as th

from sb3_uacer import experiment
from sb3_uacer.evaluation.worst_case import worst_case_evaluation


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--iterations", type=int, default=10, help="M")
    parser.add_argument("--episodes-per-iteration", type=int, default=5)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    task = "CartpoleSwingupSparse"
    config = experiment.load_config("zoo_configs/adversarial/qarl_uacer.yml", task)
    protagonist = experiment.build_trainer(config, task, seed=0, device=args.device).protagonist
    start = time.perf_counter()
    result, adversary = worst_case_evaluation(
        protagonist,
        experiment.task_env(task, config),
        args.iterations,
        args.episodes_per_iteration,
        args.eval_episodes,
        seed=0,
        device=args.device,
    )
    seconds = time.perf_counter() - start
    steps = args.iterations * args.episodes_per_iteration * 500
    print(
        f"M = {args.iterations} x {args.episodes_per_iteration} episodes ({steps} attacker steps, "
        f"{adversary._n_updates} gradient steps) + {args.eval_episodes} evaluation episodes: {seconds:.1f} s "
        f"on {args.threads} thread(s), {args.device}; return {result.mean_return:.1f}"
    )


if __name__ == "__main__":
    main()
