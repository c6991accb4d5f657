"""Cost of setting a robustness-grid point: MuJoCo's ``mj_setConst`` alone, and ``perturb``'s enter and exit.

    python benchmarks/perturb_cost.py --rounds 5 --calls 200

Per dm_control task: ``mj_setConst`` on the task's compiled model (medians of ``rounds`` rounds of
``calls`` calls), and a whole 121-point grid swept with ``perturb`` on one shared env, no episode
(milliseconds per grid point, the median of 3 sweeps). One process, the calls run on one thread.
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
from throughput import cpu_model

from sb3_uacer.envs import make_shared_env, robustness_grid
from sb3_uacer.envs.perturbation import perturb

TASKS = ("CartpoleSwingupSparse", "WalkerRun", "HopperHop", "CheetahRun")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--calls", type=int, default=200)
    args = parser.parse_args()
    print(f"{cpu_model()}, mujoco {mujoco.__version__}, {args.rounds} rounds x {args.calls} calls\n")
    print("| task | mj_setConst us (median) | min-max of rounds | perturb enter + exit, ms per grid point |")
    print("|---|---|---|---|")
    for name in TASKS:
        env = make_shared_env(name)
        model = env.model
        data = mujoco.MjData(model)
        rounds = []
        for _ in range(args.rounds):
            start = time.perf_counter()
            for _ in range(args.calls):
                mujoco.mj_setConst(model, data)
            rounds.append((time.perf_counter() - start) / args.calls * 1e6)
        sweeps = []
        for _ in range(3):
            start = time.perf_counter()
            for _, values in robustness_grid(name).points():
                with perturb(env, values):
                    pass
            sweeps.append((time.perf_counter() - start) / 121 * 1e3)
        print(
            f"| {name} | {statistics.median(rounds):.1f} | {min(rounds):.1f}-{max(rounds):.1f} | "
            f"{statistics.median(sweeps):.2f} |"
        )


if __name__ == "__main__":
    main()
