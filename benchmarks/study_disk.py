"""Estimated disk of a finished study: each run's last checkpoint (replay segments and models).

    python benchmarks/study_disk.py benchmarks/study_paper.yml benchmarks/study_paper_k.yml

Per run and agent, the replay segments hold every transition once (up to the buffer's size), each row
(2 x observation + action + 3) float32 (observation, next observation, action, reward, done, timeout),
as ``benchmarks/checkpoint_cost.md`` measured them. A model's zip is taken as 4 bytes per parameter of
its policy (actor, critics, target critics) and of Adam's two moments of the actor and the critics; for
the WalkerRun K = 5 protagonist that gives 12.90 MB against the 12.94 MB of its zip after one gradient
step (``checkpoint_cost.py``). The final models are hard links to the last checkpoint's, so they are
counted once. The dimensions and parameter counts come from building each distinct run's agents (with
a small buffer: the estimate does not allocate the real one). Arithmetic, not a measurement.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable

from torch import nn

from sb3_uacer import experiment
from sb3_uacer.envs import TASKS
from sb3_uacer.sweep import load_study

ROW_EXTRA = 3
"""float32 columns of a replay row besides the observations and the action: reward, done, timeout."""


def _parameters(module: nn.Module) -> int:
    return sum(parameter.numel() for parameter in module.parameters())


def run_bytes(config: dict, task: str, n_iterations: int) -> tuple[int, int]:
    """Bytes of one finished run's replay segments and of its models."""
    built = dict(config)
    for agent in ("protagonist", "adversary"):
        if isinstance(built.get(agent), dict):
            built[agent] = {**built[agent], "buffer_size": 1000, "precision": "fp32"}
    trainer = experiment.build_trainer(built, task, seed=0, device="cpu")
    horizon = TASKS[task][1].get("horizon", 500)
    rows = n_iterations * config["episodes_per_agent"] * horizon
    segments = models = 0
    for agent, model in trainer.models.items():
        observation, action = model.observation_space.shape[0], model.action_space.shape[0]
        capacity = config[agent].get("buffer_size", 1_000_000)
        segments += min(rows, capacity) * (2 * observation + action + ROW_EXTRA) * 4
        actor, critic, target = (_parameters(m) for m in (model.actor, model.critic, model.critic_target))
        models += 4 * (actor + critic + target + 2 * (actor + critic))
    return segments, models


def study_bytes(paths: Iterable[str]) -> tuple[int, int, int]:
    """Runs, segment bytes and model bytes of the studies ``paths``."""
    cache: dict[tuple, tuple[int, int]] = {}
    runs = segments = models = 0
    for path in paths:
        for run in load_study(path).runs:
            config = experiment.load_config(run.config, run.task, list(run.params))
            key = (
                str(run.config),
                run.task,
                run.n_iterations,
                tuple(p for p in run.params if "precision" not in p),
            )
            if key not in cache:
                cache[key] = run_bytes(config, run.task, run.n_iterations)
            runs += 1
            segments += cache[key][0]
            models += cache[key][1]
    return runs, segments, models


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("studies", nargs="+")
    args = parser.parse_args()
    runs, segments, models = study_bytes(args.studies)
    print(
        f"{runs} runs: replay segments {segments / 1e9:.1f} GB, models {models / 1e9:.1f} GB, "
        f"together {(segments + models) / 1e9:.1f} GB"
    )


if __name__ == "__main__":
    main()
