"""UACERSAC (K = 5) against SB3's SAC on Pendulum-v1 with the rl-zoo SAC settings.

rl-zoo's hyperparameters for SAC on Pendulum-v1: 20k steps, learning rate 1e-3, the rest SB3's
defaults. Both algorithms get them; UACERSAC keeps its own ensemble defaults (K = 5, diverse,
TDU). Each (algorithm, seed) run is its own process with one torch thread; the final model is
evaluated deterministically. The rl-zoo reference for SAC is -156.995 +- 88.714.

    python benchmarks/pendulum.py --seeds 0 1 2 --workers 2 --write benchmarks/pendulum.md
    python benchmarks/pendulum.py --algos UACERSAC --precision fp32 bf16 --write benchmarks/pendulum_precision.md

``--precision`` lists UACERSAC's precisions (``UACERSAC bf16`` in the table); SB3's SAC is fp32.
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import time

import gymnasium as gym
import numpy as np

ZOO_SAC_PENDULUM = dict(learning_rate=1e-3)
TIMESTEPS = 20_000


def run(job: tuple[str, str, int, int, int]) -> dict:
    algo_name, precision, seed, timesteps, eval_episodes = job
    import torch as th
    from stable_baselines3 import SAC
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    from sb3_uacer import UACERSAC

    th.set_num_threads(1)
    if algo_name == "SAC":
        model = SAC("MlpPolicy", "Pendulum-v1", seed=seed, **ZOO_SAC_PENDULUM)
    else:
        model = UACERSAC("MlpPolicy", "Pendulum-v1", seed=seed, precision=precision, **ZOO_SAC_PENDULUM)
    start = time.perf_counter()
    model.learn(timesteps)
    seconds = time.perf_counter() - start
    env = Monitor(gym.make("Pendulum-v1"))
    env.reset(seed=10_000 + seed)
    returns, _ = evaluate_policy(model, env, n_eval_episodes=eval_episodes, return_episode_rewards=True)
    name = algo_name if precision == "fp32" else f"{algo_name} {precision}"
    return {"algo": name, "seed": seed, "returns": returns, "seconds": seconds}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--timesteps", type=int, default=TIMESTEPS)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--algos", nargs="+", default=["UACERSAC", "SAC"], choices=["UACERSAC", "SAC"])
    parser.add_argument("--precision", nargs="+", default=["fp32"], choices=["fp32", "bf16"])
    parser.add_argument("--write", help="write the Markdown results to this file")
    args = parser.parse_args(argv)

    variants = [
        (algo, precision)
        for algo in args.algos
        for precision in (args.precision if algo == "UACERSAC" else ["fp32"])
    ]
    jobs = [
        (algo, precision, seed, args.timesteps, args.eval_episodes)
        for seed in args.seeds
        for algo, precision in variants
    ]
    wall = time.perf_counter()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        results = pool.map(run, jobs, chunksize=1)
    wall = time.perf_counter() - wall

    lines = [
        "| algorithm | per-seed mean return | mean over seeds | std over all episodes | train minutes / run |",
        "|---|---|---|---|---|",
    ]
    for algo in dict.fromkeys(r["algo"] for r in results):
        runs = [r for r in results if r["algo"] == algo]
        per_seed = ", ".join(f"{np.mean(r['returns']):.1f}" for r in runs)
        episodes = np.concatenate([r["returns"] for r in runs])
        minutes = np.mean([r["seconds"] for r in runs]) / 60
        lines.append(
            f"| {algo} | {per_seed} | {np.mean([np.mean(r['returns']) for r in runs]):.1f} | "
            f"{episodes.std():.1f} | {minutes:.1f} |"
        )
    table = "\n".join(lines)
    print(table)
    if args.write:
        command = "python benchmarks/pendulum.py " + " ".join(argv if argv is not None else sys.argv[1:])
        with open(args.write, "w") as handle:
            handle.write(
                "# Pendulum-v1, rl-zoo SAC settings (20k steps, lr 1e-3)\n\n"
                f"Command: `{command}` (wall clock {wall / 60:.0f} min, {args.workers} processes of 1 thread)\n\n"
                f"Seeds {args.seeds}, {args.eval_episodes} deterministic evaluation episodes per seed.\n"
                "rl-zoo reference for SB3 SAC: -156.995 +- 88.714.\n\n"
                f"{table}\n"
            )


if __name__ == "__main__":
    main()
