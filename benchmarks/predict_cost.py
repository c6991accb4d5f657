"""us per ``predict`` of a paper-size UACERSAC actor with torch's distribution argument checks on and off.

    python benchmarks/predict_cost.py --rounds 8 --calls 300

Every env step of an adversarial phase asks two actors for an action (the learner's rollout step and the
frozen opponent), and every sweep episode step one: a batch-1 ``predict``, where SB3 builds a torch
``Normal`` whose argument checks (``validate_args``) cost a fixed time per call. The command line turns
them off (``sb3_uacer.common.process.tune_process``); this measures what that saves, interleaving the two
settings by round in one process, and checks that the sampled actions are the same bit for bit.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch as th
from throughput import cpu_model

from sb3_uacer import UACERSAC
from sb3_uacer.envs import ProtagonistView


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", default="WalkerRun")
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--calls", type=int, default=300)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    env = ProtagonistView(args.task)
    model = UACERSAC("MlpPolicy", env, policy_kwargs=dict(net_arch=[256, 256, 256], n_critics=5), seed=0)
    observation, _ = env.reset(seed=0)

    def per_call(validate: bool) -> float:
        th.distributions.Distribution.set_default_validate_args(validate)
        start = time.perf_counter()
        for _ in range(args.calls):
            model.predict(observation, deterministic=False)
        return (time.perf_counter() - start) / args.calls * 1e6

    timings: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(args.rounds):
        for validate in (True, False):
            timings[validate].append(per_call(validate))
    actions = {}
    for validate in (True, False):
        th.distributions.Distribution.set_default_validate_args(validate)
        th.manual_seed(0)
        actions[validate] = np.stack([model.predict(observation)[0] for _ in range(20)])
    th.distributions.Distribution.set_default_validate_args(True)
    print(f"{cpu_model()}, {args.threads} thread(s), {args.task}, 3 x 256 actor, batch 1")
    print(f"{args.rounds} rounds x {args.calls} calls, interleaved\n")
    print("| distribution checks | us per predict (median) | min-max of rounds |")
    print("|---|---|---|")
    for validate, label in ((True, "on (torch's default)"), (False, "off (the command line)")):
        values = timings[validate]
        print(f"| {label} | {statistics.median(values):.0f} | {min(values):.0f}-{max(values):.0f} |")
    print(f"\nsampled actions bit-identical: {bool(np.array_equal(actions[True], actions[False]))}")


if __name__ == "__main__":
    main()
