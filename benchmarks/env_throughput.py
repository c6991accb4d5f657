"""Steps per second of every registered task: the raw task vs the shared env vs each view.

"raw" is the task without this package: ``dm_control.suite.load`` (dict observations, as dm_control
returns them), the unwrapped Gymnasium MuJoCo env, or Gymnasium's ``PendulumEnv``. For the dm_control
tasks shimmy's ``dm_control/...-v0`` plus ``FlattenObservation`` is measured too, the route this
package does not take. Every variant replays the same random protagonist actions with a zero
adversary (the trivial opponent of the views), so all do the same physics work and the differences
are wrapper cost. Variants are interleaved within each round; the table reports medians over rounds.
Time is this process's CPU time, so other work on a shared machine slows the rates less than wall time.

    python benchmarks/env_throughput.py --output benchmarks/env_throughput.md
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import sb3_uacer.envs as adversarial_envs
from sb3_uacer.envs.registration import TASKS

Stepper = Callable[[np.ndarray], bool]  # takes a protagonist action, returns whether the episode ended
Resetter = Callable[[int | None], object]  # seeded at the start of a round, unseeded within it (as SB3 does)


def _raw_stepper(name: str, horizon: int) -> tuple[Stepper, Resetter]:
    """The task as its own library provides it, reset after ``horizon`` steps like the shared env."""
    entry_point, kwargs = TASKS[name]
    elapsed = [0]
    if entry_point.endswith("DMControlAdversarialEnv"):
        from dm_control import suite

        dm_env = suite.load(kwargs["domain"], kwargs["task"])

        def step(action: np.ndarray) -> bool:
            dm_env.step(action)
            elapsed[0] += 1
            return elapsed[0] >= horizon

        def reset(seed: int | None) -> None:
            elapsed[0] = 0
            if seed is not None:
                dm_env.task.random.seed(seed)
            dm_env.reset()

        return step, reset
    if entry_point.endswith("GymMujocoAdversarialEnv"):
        task = gym.make(kwargs["gym_id"], disable_env_checker=True).unwrapped
    else:
        from gymnasium.envs.classic_control.pendulum import PendulumEnv

        task = PendulumEnv()
    return _gym_stepper(task, horizon)


def _gym_stepper(env: gym.Env, horizon: int) -> tuple[Stepper, Resetter]:
    elapsed = [0]

    def step(action: np.ndarray) -> bool:
        _, _, terminated, truncated, _ = env.step(action)
        elapsed[0] += 1
        return terminated or truncated or elapsed[0] >= horizon

    def reset(seed: int | None) -> None:
        elapsed[0] = 0
        env.reset(seed=seed)

    return step, reset


def _shared_stepper(name: str) -> tuple[Stepper, Resetter]:
    env = adversarial_envs.make_shared_env(name)
    zero_force = np.zeros(env.adversary_action_space.shape, dtype=np.float32)

    def step(action: np.ndarray) -> bool:
        _, _, terminated, truncated, _ = env.step(action, zero_force)
        return terminated or truncated

    return step, lambda seed: env.reset(seed=seed)


def _view_steppers(name: str) -> dict[str, tuple[Stepper, Resetter]]:
    protagonist = adversarial_envs.ProtagonistView(name)
    zero_force = np.zeros(protagonist.shared_env.adversary_action_space.shape, dtype=np.float32)
    protagonist.set_opponent(lambda observation: zero_force)
    protagonist_step, protagonist_reset = _gym_stepper(protagonist, sys.maxsize)
    adversary = adversarial_envs.AdversaryView(name)
    adversary_step, adversary_reset = _gym_stepper(adversary, sys.maxsize)
    # The adversary view's own action is the zero force; the replayed action is its opponent's.
    replayed: list[np.ndarray] = []
    adversary.set_opponent(lambda observation: replayed[0])

    def adversary_stepper(action: np.ndarray) -> bool:
        replayed[:] = [action]
        return adversary_step(zero_force)

    return {
        "protagonist view": (protagonist_step, protagonist_reset),
        "adversary view": (adversary_stepper, adversary_reset),
    }


def _shimmy_stepper(name: str, horizon: int) -> tuple[Stepper, Resetter]:
    import shimmy
    from gymnasium.wrappers import FlattenObservation

    gym.register_envs(shimmy)
    kwargs = TASKS[name][1]
    env = FlattenObservation(gym.make(f"dm_control/{kwargs['domain']}-{kwargs['task']}-v0").unwrapped)
    return _gym_stepper(env, horizon)


def _time(stepper: tuple[Stepper, Resetter], actions: np.ndarray) -> float:
    step, reset = stepper
    reset(0)
    start = time.process_time()
    for action in actions:
        if step(action):
            reset(None)
    return len(actions) / (time.process_time() - start)


def measure(name: str, steps: int, rounds: int) -> dict[str, list[float]]:
    """Steps/s of each variant of ``name`` in each of ``rounds`` interleaved rounds."""
    horizon = adversarial_envs.make_shared_env(name).horizon
    steppers = {"raw": _raw_stepper(name, horizon)}
    if TASKS[name][0].endswith("DMControlAdversarialEnv"):
        steppers["shimmy + flatten"] = _shimmy_stepper(name, horizon)
    steppers["shared env"] = _shared_stepper(name)
    steppers.update(_view_steppers(name))
    space = adversarial_envs.make_shared_env(name).protagonist_action_space
    space.seed(0)
    actions = np.stack([space.sample() for _ in range(steps)])
    rates: dict[str, list[float]] = {variant: [] for variant in steppers}
    for _ in range(rounds):
        for variant, stepper in steppers.items():
            rates[variant].append(_time(stepper, actions))
    return rates


def _cell(raw: float, rate: float | None) -> str:
    """Steps/s and the extra time per step relative to the raw task (raw rate / rate - 1)."""
    return "" if rate is None else f"{rate:,.0f} ({(raw / rate - 1) * 100:+.0f}%)"


def _fastest_quarter(rates: list[float]) -> float:
    """The mean rate of the fastest quarter of the rounds."""
    fastest = sorted(rates, reverse=True)[: max(1, len(rates) // 4)]
    return statistics.fmean(fastest)


def table(results: dict[str, dict[str, list[float]]]) -> str:
    """Medians per variant; the shared env's extra time per step from the medians and from the fastest rounds.

    Other processes only ever slow a round down, so on a shared machine the fastest rounds are the
    closer estimate of the wrapper's own cost: the last columns compare the fastest quarter of the
    rounds (and the single fastest round) of the shared env and of the raw task.
    """
    variants = ("shimmy + flatten", "shared env", "protagonist view", "adversary view")
    lines = [
        "| task | raw | "
        + " | ".join(variants)
        + " | shared env, fastest quarter | shared env: extra us/step, median (fastest) |",
        "|---|" + "---|" * (len(variants) + 3),
    ]
    for name, rates in results.items():
        medians = {variant: statistics.median(values) for variant, values in rates.items()}
        raw = medians["raw"]
        extra = (1 / medians["shared env"] - 1 / raw) * 1e6
        fastest_extra = (1 / max(rates["shared env"]) - 1 / max(rates["raw"])) * 1e6
        quarter = _cell(_fastest_quarter(rates["raw"]), _fastest_quarter(rates["shared env"]))
        cells = " | ".join(_cell(raw, medians.get(variant)) for variant in variants)
        lines.append(f"| {name} | {raw:,.0f} | {cells} | {quarter} | {extra:.1f} ({fastest_extra:.1f}) |")
    return "\n".join(lines)


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            model = next(line.split(":", 1)[1].strip() for line in cpuinfo if line.startswith("model name"))
    except (OSError, StopIteration):
        model = platform.machine()
    return f"{model}, {os.cpu_count()} cores"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="*", default=list(TASKS), help="task names (default: all)")
    parser.add_argument("--steps", type=int, default=1000, help="steps per variant per round")
    parser.add_argument("--rounds", type=int, default=15, help="interleaved rounds (medians are reported)")
    parser.add_argument("--output", help="also write the table to this Markdown file")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()[0]
    results = {}
    for name in args.tasks:
        results[name] = measure(name, args.steps, args.rounds)
        print(
            name, {variant: round(statistics.median(r)) for variant, r in results[name].items()}, flush=True
        )
    text = table(results)
    print(text)
    if args.output:
        command = "python benchmarks/env_throughput.py " + " ".join(
            argv if argv is not None else sys.argv[1:]
        )
        header = (
            "# Environment throughput (steps per CPU-second, medians of interleaved rounds)\n\n"
            f"Command: `{command}`\n\n"
            f"Machine: {_cpu()}; Python {platform.python_version()}, numpy {np.__version__}, "
            f"gymnasium {gym.__version__}. 1-minute load average {load_before:.1f} before and "
            f"{os.getloadavg()[0]:.1f} after the run (above 1: other work shared the cores).\n\n"
            "Steps per CPU-second; in brackets the extra time per step relative to the raw task.\n\n"
        )
        with open(args.output, "w") as output:
            output.write(header + text + "\n")


if __name__ == "__main__":
    main()
