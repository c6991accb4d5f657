"""Cost of one MAS perturbation (CAT's adversary) per env step, for both densities.

    python benchmarks/mas_cost.py --states 300 --threads 1

The protagonist is CAT's (``zoo_configs/adversarial/cat.yml``: UACERSAC, 3 x 256, K = 2) on WalkerRun,
untrained; the states are those its own sampled actions visit. Each perturbation is one env's action
at the full radius B = 1 (the last 20% of a paper run), as ``MASActionEnv`` calls it with one env.
Results: benchmarks/mas_cost.md.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch as th

from sb3_uacer import experiment
from sb3_uacer.adversarial.cat import DENSITIES, MASAdversary


def visited_states(model, env, n_states: int) -> tuple[np.ndarray, np.ndarray]:
    """Every third state of the model's own rollout, with the normalised action it samples there."""
    observations, actions = [], []
    obs = env.reset()
    while len(observations) < n_states:
        for _ in range(3):
            action, _ = model.predict(obs, deterministic=False)
            obs, _, _, _ = env.step(action)
        observations.append(obs[0])
        actions.append(model.policy.scale_action(model.predict(obs, deterministic=False)[0])[0])
    return np.stack(observations), np.stack(actions).astype(np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--states", type=int, default=300)
    parser.add_argument("--radius", type=float, default=1.0)
    parser.add_argument("--rounds", type=int, default=3, help="interleaved timing rounds per density")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    task = "WalkerRun"
    config = experiment.load_config("zoo_configs/adversarial/cat.yml", task, ["protagonist.buffer_size:1000"])
    model = experiment.build_trainer(config, task, seed=0, device="cpu").protagonist
    observations, actions = visited_states(model, model.get_env(), args.states)
    adversaries = {density: MASAdversary(model.policy, density=density) for density in DENSITIES}
    times: dict[str, list[float]] = {density: [] for density in DENSITIES}
    for _ in range(args.rounds):
        for density, adversary in adversaries.items():
            start = time.perf_counter()
            for observation, action in zip(observations, actions, strict=True):
                adversary.perturb(observation[None], action[None], args.radius)
            times[density].append((time.perf_counter() - start) / len(observations))
    print(
        f"{task}, {args.states} states, radius {args.radius}, {args.threads} thread(s), torch {th.__version__}"
    )
    print(
        "| density | ms per perturbation (median of rounds) | descent steps, mean (min-max) | mean L2 change |"
    )
    print("|---|---|---|---|")
    for density, adversary in adversaries.items():
        perturbed, steps = adversary.perturb(observations, actions, args.radius)
        change = np.linalg.norm(perturbed - actions, axis=1).mean()
        print(
            f"| {density} | {np.median(times[density]) * 1e3:.2f} | {steps.mean():.1f} ({steps.min()}-{steps.max()}) "
            f"| {change:.3f} |"
        )


if __name__ == "__main__":
    main()
