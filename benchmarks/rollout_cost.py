"""ms per env step of an adversarial phase outside the gradient step: the learner's rollout step
(SB3's loop, its ``predict``), the frozen opponent's ``predict`` and the physics.

    python benchmarks/rollout_cost.py --rounds 10 --threads 1

Both agents are UACERSAC at the paper's size (3 x 256, K = 5), untrained, in RARL's alternation. Each
gradient step is replaced by what it does before its arithmetic, ``policy.set_training_mode(True)``,
so the loop toggles the learner's mode as in a real run (``learning_starts=0``, one step per env
step). Two variants, interleaved by iteration: ``package`` (``ActorChoicePolicy.set_training_mode``,
which skips the module walk when nothing changes) and ``SB3`` (SB3's ``SACPolicy.set_training_mode``,
which walks every module on every call). Results: benchmarks/rollout_cost.md.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch as th
from stable_baselines3.sac.policies import SACPolicy
from throughput import cpu_model

from sb3_uacer import UACERSAC, AdversarialTrainer
from sb3_uacer.common.policies import ActorChoicePolicy
from sb3_uacer.envs import AdversaryView, ProtagonistView, make_shared_env

TASKS = ("CartpoleSwingupSparse", "WalkerRun", "HopperHop", "CheetahRun")
VARIANTS = {"package": ActorChoicePolicy.set_training_mode, "SB3": SACPolicy.set_training_mode}


def trainer_of(task: str, horizon: int) -> AdversarialTrainer:
    shared = make_shared_env(task, horizon=horizon)
    policy_kwargs = dict(net_arch=[256, 256, 256], n_critics=5)
    agents = [
        UACERSAC("MlpPolicy", view(lambda: shared), learning_starts=0, policy_kwargs=policy_kwargs, seed=seed)
        for seed, view in enumerate((ProtagonistView, AdversaryView))
    ]
    for agent in agents:
        policy = agent.policy
        agent.train = lambda gradient_steps, batch_size, policy=policy: policy.set_training_mode(True)
    return AdversarialTrainer(*agents, method="rarl", n_iterations=1, episodes_per_agent=1)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--rounds", type=int, default=10, help="iterations timed per variant")
    parser.add_argument(
        "--horizon", type=int, default=500, help="env steps per episode (the tasks' own: 1000)"
    )
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    print(
        f"{args.rounds} rounds of one RARL iteration (2 phases of one {args.horizon}-step episode), "
        f"{args.threads} thread(s), torch {th.__version__}, {cpu_model()}\n"
    )
    print("| task | package: ms per env step (median) | SB3's set_training_mode | saved |")
    print("|---|---|---|---|")
    for task in args.tasks:
        trainer = trainer_of(task, args.horizon)
        trainer.learn()  # warm-up
        times: dict[str, list[float]] = {name: [] for name in VARIANTS}
        for _ in range(args.rounds):
            for name, method in VARIANTS.items():
                ActorChoicePolicy.set_training_mode = method  # type: ignore[method-assign]
                trainer.n_iterations += 1
                start = time.perf_counter()
                trainer.learn()
                times[name].append((time.perf_counter() - start) / (2 * args.horizon) * 1e3)
        ActorChoicePolicy.set_training_mode = VARIANTS["package"]  # type: ignore[method-assign]
        package, sb3 = (statistics.median(times[name]) for name in VARIANTS)
        print(f"| {task} | {package:.3f} | {sb3:.3f} | {sb3 - package:.3f} ({1 - package / sb3:.0%}) |")


if __name__ == "__main__":
    main()
