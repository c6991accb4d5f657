"""Estimated compute of a study's runs, from measured step costs (CPU, 3 x 256 networks).

    python benchmarks/study_cost.py benchmarks/study_paper.yml benchmarks/study_paper_k.yml
    python benchmarks/study_cost.py --costs amx-bf16 benchmarks/study_paper.yml benchmarks/study_paper_k.yml

Per run: gradient steps (per agent: (env steps - learning_starts) / train_freq) times the measured cost
of one gradient step at the run's K and diversity, plus every training env step at the rollout cost
measured for the run's task (``ROLLOUT_MS``), every robustness-sweep step at the sweep cost measured
for the run's task and ``evaluation.n_envs`` (``SWEEP_MS``), and for CAT every perturbed env step at
``MAS_MS``. The gradient-step costs are benchmarks/throughput.md's ms per env step (one gradient step
per env step, batch 256, 3 x 256) minus its ~1.5 ms of rollout, interpolated linearly in K between the
measured K = 2, 5, 10. ``--costs`` picks the measurement: ``avx512-fp32``
(2 threads on the AVX-512 VM, 2026-12-13; one thread taken as 1.47x slower, a factor from
another machine: see ``ONE_THREAD``), ``amx-fp32`` and
``amx-bf16`` (1 thread on the Xeon with AMX, 2026-12-15, ``precision="fp32"`` / ``"bf16"``). Only runs
at the paper's network size are estimated: smaller networks are far cheaper and not covered.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from sb3_uacer import experiment
from sb3_uacer.adversarial import METHODS
from sb3_uacer.envs import TASKS
from sb3_uacer.sweep import load_study

MEASURED_K = (2, 5, 10)
PENDULUM_ROLLOUT_MS = 1.5
"""ms per env step outside the gradient step in throughput.md's Pendulum figures (PERFORMANCE.md: 1.3-1.7
ms for SB3's SAC), taken off them to leave the gradient step."""
ROLLOUT_MS = {
    "CartpoleSwingupSparse": 1.168,
    "WalkerRun": 1.277,
    "HopperHop": 1.174,
    "CheetahRun": 1.169,
}
"""ms per training env step of an adversarial phase outside the gradient step (SB3's loop, the learner's
and the frozen opponent's ``predict``, the physics) by task: ``python benchmarks/rollout_cost.py --rounds
10`` on one thread of the 2-core AMD EPYC (2026-12-18, benchmarks/rollout_cost.md)."""
SWEEP_MS = {
    "CartpoleSwingupSparse": {1: 0.594, 11: 0.196},
    "WalkerRun": {1: 0.677, 11: 0.300},
    "HopperHop": {1: 0.633, 11: 0.213},
    "CheetahRun": {1: 0.568, 11: 0.149},
}
"""ms per robustness-sweep episode step (3 x 256 actor's predict + physics) by task and ``evaluation.n_envs``:
``python benchmarks/sweep_throughput.py --rounds 5`` on one thread of a 2-core AMD EPYC (2026-12-17,
benchmarks/sweep_throughput.md). The other costs are other machines': a mix, as an estimate."""
MAS_MS = {"reference": 0.74, "squashed": 3.03}
"""ms per CAT env step perturbed by MAS, by density, at the full radius (the reference density's
descent runs all 27 steps at any radius > 0): ``python benchmarks/mas_cost.py`` on WalkerRun, one
thread of the 2-core AMD EPYC (2026-12-17, benchmarks/mas_cost.md)."""
ONE_THREAD = 1.47
"""1-thread / 2-thread time of a gradient step, used to scale the ``avx512-fp32`` costs to one thread.
Not measured on the AVX-512 VM those costs come from: it is SB3's SAC, K = 2, on another machine, the
2-core AMD EPYC under KVM of /work/shared/reference/PERFORMANCE.md (``train()`` 43.3 / 29.5 ms per step;
that file calls the CPU Zen 1, family and model not recorded). The AVX-512 VM's own 1- and 2-thread
runs of 2026-12-13 (benchmarks/throughput.md, two runs of the same day) give per K: env steps/s 1.24x
(SB3 SAC K = 2), 1.20x (SB3 K = 5), 1.34x / 1.25x (UACERSAC K = 2 diversity off / on), 1.38x / 1.53x
(K = 5); gradient step alone (ms per env step minus 1.5 ms) 1.37x / 1.26x at K = 2, 1.39x / 1.56x at
K = 5, K = 10 not measured on one thread. Those in place of 1.47 give 1,807 core-hours for the paper
studies instead of 1,770 (K = 10 kept at 1.47; 1,820 with K = 5's ratios there): K = 2 runs cheaper,
the K = 5 UACER runs 875 -> 923 (benchmarks/study_paper.md)."""


@dataclass(frozen=True)
class StepCosts:
    """ms per gradient step by diversity at K = 2, 5, 10, and the threads they were measured on."""

    gradient_ms: dict[bool, tuple[float, float, float]]
    threads: int


def _minus_rollout(*ms_per_env_step: float) -> tuple[float, float, float]:
    return tuple(ms - PENDULUM_ROLLOUT_MS for ms in ms_per_env_step)  # type: ignore[return-value]


COSTS = {
    "avx512-fp32": StepCosts({False: (15.0, 28.8, 44.6), True: (17.1, 30.5, 53.1)}, threads=2),
    "amx-fp32": StepCosts(
        {False: _minus_rollout(15.1, 29.4, 55.3), True: _minus_rollout(16.2, 32.6, 65.3)}, 1
    ),
    "amx-bf16": StepCosts(
        {False: _minus_rollout(11.2, 17.3, 27.0), True: _minus_rollout(12.4, 19.7, 34.0)}, 1
    ),
}
"""The measured step costs (throughput.md's tables)."""


def run_hours(config: dict, task: str, n_iterations: int, costs: StepCosts) -> tuple[float, float, str]:
    """Hours of one run's gradient steps on ``costs.threads`` threads, of the rest (rollouts and sweeps,
    measured on one thread), and the run's kind (for the summary)."""
    agent = config["protagonist"]
    policy_kwargs = agent.get("policy_kwargs", {})
    if policy_kwargs.get("net_arch") != [256, 256, 256]:
        raise SystemExit(f"{config['source']}: only 3 x 256 runs are estimated, got {policy_kwargs}")
    k, diversity = policy_kwargs.get("n_critics", 5), policy_kwargs.get("diversity", True)
    horizon = TASKS[task][1].get("horizon", 500)
    agents = 2 if METHODS[config["method"]].needs_adversary else 1
    env_steps = n_iterations * config["episodes_per_agent"] * horizon
    gradient_steps = max(env_steps - agent.get("learning_starts", 100), 0) / agent.get("train_freq", 1)
    gradient_ms = float(np.interp(k, MEASURED_K, costs.gradient_ms[diversity]))
    evaluation = config["evaluation"].get("every_iterations", 5)
    grid_points = 121
    eval_steps = (n_iterations // evaluation) * grid_points * horizon
    n_envs = config["evaluation"].get("n_envs", 1)
    if n_envs not in SWEEP_MS.get(task, {}):
        raise SystemExit(
            f"{config['source']}: no sweep cost measured for {task} with n_envs {n_envs}: see SWEEP_MS"
        )
    other_ms = agents * env_steps * ROLLOUT_MS[task] + eval_steps * SWEEP_MS[task][n_envs]
    if config["method"] == "cat":  # MAS runs in the iterations whose radius is above 0
        method = METHODS["cat"](**config.get("method_kwargs", {}))
        start = method.curriculum[0]
        perturbed = sum(i / n_iterations > start for i in range(1, n_iterations + 1)) / n_iterations
        other_ms += perturbed * env_steps * MAS_MS[method.density]
    kind = f"{'adversarial' if agents == 2 else 'single agent'}, K = {k}{' diverse' if diversity else ''}"
    return agents * gradient_steps * gradient_ms / 3.6e6, other_ms / 3.6e6, kind


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("studies", nargs="+")
    parser.add_argument("--costs", choices=sorted(COSTS), default="avx512-fp32")
    parser.add_argument("--n-envs", type=int, help="override the studies' evaluation.n_envs (1: one env)")
    args = parser.parse_args()
    costs = COSTS[args.costs]
    overrides = [] if args.n_envs is None else [f"evaluation.n_envs:{args.n_envs}"]
    one_thread = ONE_THREAD if costs.threads == 2 else 1.0
    hours: dict[str, list[float]] = defaultdict(list)  # per kind: each run's hours on costs.threads
    core_hours: dict[str, float] = defaultdict(float)  # per kind: with one thread per run
    for path in args.studies:
        for run in load_study(path).runs:
            config = experiment.load_config(run.config, run.task, [*run.params, *overrides])
            gradient, other, kind = run_hours(config, run.task, run.n_iterations, costs)
            hours[kind].append(gradient + other)
            core_hours[kind] += gradient * one_thread + other
    threads = f"{costs.threads} thread{'s' if costs.threads > 1 else ''}"
    print(f"| runs | kind | hours per run ({threads}) | core-hours (1 thread per run) |")
    print("|---|---|---|---|")
    for kind, runs in sorted(hours.items()):
        print(f"| {len(runs)} | {kind} | {np.mean(runs):.1f} | {core_hours[kind]:.0f} |")
    n_runs = sum(len(runs) for runs in hours.values())
    print(f"| {n_runs} | all | | {sum(core_hours.values()):.0f} |")


if __name__ == "__main__":
    main()
