"""Bytes written and seconds per checkpoint of a WalkerRun run with the paper's buffer_size 1e6.

The run is the paper's QARL + UACER config (``zoo_configs/adversarial/qarl_uacer.yml``, WalkerRun:
K = 5 critics of 3 x 256, buffer 1e6, observations of 24 + 1 (the appended temperature), actions 6
and 4). Instead of training, each iteration adds to each agent's replay buffer as many synthetic
transitions of the right shapes as one phase does (5 episodes x 500 steps = 2,500; the last step
of each episode a time-limit truncation) and advances ``num_timesteps`` as training would; then the
trainer writes its checkpoint (``AdversarialTrainer.save``, as ``CheckpointEveryIterations`` does).
What a checkpoint writes of a replay buffer depends on its rows, not on their values.

"before" is SB3's ``save_replay_buffer`` (the pickle that format-1 checkpoints held), measured at
the reported iterations; "after" is the trainer's segments plus manifest. The models (SB3 zips
with optimizer states) are written the same way in both, and counted apart. At the end the newest
checkpoint is loaded and its buffers are compared with the in-memory ones bit for bit. Last, each
agent takes one gradient step (so Adam's two moment tensors per parameter exist, as in any trained
agent) and is saved: the size of a trained agent's zip. The notes under the table are computed from
these measurements (scaled to a paper run's 200 iterations where fewer ran).

    python benchmarks/checkpoint_cost.py --output benchmarks/checkpoint_cost.md
    python benchmarks/checkpoint_cost.py --iterations 10 --report 1 10     # a short check
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shlex
import shutil
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import Logger
from throughput import cpu_model

from sb3_uacer import AdversarialTrainer
from sb3_uacer.common.replay_checkpoint import SEGMENTS, ReplayCheckpointer, manifest_name
from sb3_uacer.experiment import build_trainer, load_config, task_env

CONFIG = "zoo_configs/adversarial/qarl_uacer.yml"
TASK = "WalkerRun"
MB = 1e6
PAPER_ITERATIONS = 200
"""Iterations of a paper run, the scale the notes extrapolate to when fewer were measured."""


def _files(path: Path) -> dict[Path, int]:
    return {file: file.stat().st_size for file in path.rglob("*") if file.is_file()}


def _add_phase(buffer: ReplayBuffer, episodes: int, horizon: int, rng: np.random.Generator) -> int:
    """One phase's transitions (``episodes`` x ``horizon``), synthetic values of the right shapes."""
    shape = (buffer.n_envs, *buffer.obs_shape)
    for _ in range(episodes):
        observation = rng.standard_normal(shape, dtype=np.float32)
        for step in range(horizon):
            next_observation = rng.standard_normal(shape, dtype=np.float32)
            last = step == horizon - 1
            buffer.add(
                observation,
                next_observation,
                rng.uniform(-1, 1, (buffer.n_envs, buffer.action_dim)).astype(np.float32),
                rng.standard_normal(buffer.n_envs).astype(np.float32),
                np.array([last]),
                [{"TimeLimit.truncated": last}],
            )
            observation = next_observation
    return episodes * horizon


@contextlib.contextmanager
def _timed(owner: Any, method: str, seconds: dict[str, float], key: Callable[..., str]) -> Iterator[None]:
    """Adds the seconds of every call of ``owner.method`` to ``seconds[key(*args)]``.

    Patch classes, not models: an instance attribute would be pickled into the model's zip.
    """
    original = getattr(owner, method)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            seconds[key(*args)] += time.perf_counter() - start

    setattr(owner, method, wrapper)
    try:
        yield
    finally:
        setattr(owner, method, original)


def run(iterations: int, report: list[int], root: Path) -> dict[str, Any]:
    config = load_config(CONFIG, TASK)
    trainer = build_trainer(config, TASK, seed=0, device="cpu")
    trainer.method.setup(trainer)
    horizon = trainer.protagonist_view.shared_env.horizon
    episodes = trainer.episodes_per_agent
    rng = np.random.default_rng(0)
    rows: dict[int, dict[str, Any]] = {}
    after_replay_total: dict[str, int] = defaultdict(int)
    checkpoints, before_folder = root / "checkpoints", root / "before"
    agents = {id(model): agent for agent, model in trainer.models.items()}
    manifest_bytes: dict[str, list[int]] = defaultdict(list)  # per agent, after each iteration
    for iteration in range(1, iterations + 1):
        for model in trainer.models.values():
            model.num_timesteps += _add_phase(model.replay_buffer, episodes, horizon, rng)
        trainer.iteration = iteration
        seconds: dict[str, float] = defaultdict(float)
        existing = _files(checkpoints) if checkpoints.exists() else {}
        with contextlib.ExitStack() as stack:
            stack.enter_context(
                _timed(ReplayCheckpointer, "write", seconds, lambda _, name, *__: f"{name}.replay")
            )
            for model_class in {type(model) for model in trainer.models.values()}:
                stack.enter_context(_timed(model_class, "save", seconds, lambda model, *_: agents[id(model)]))
            start = time.perf_counter()
            folder = trainer.save(checkpoints)
            total_seconds = time.perf_counter() - start
        new = {file: size for file, size in _files(checkpoints).items() if file not in existing}
        row: dict[str, Any] = {"stored": trainer.protagonist.replay_buffer.size(), "save_s": total_seconds}
        for agent in trainer.models:
            manifest_bytes[agent].append((folder / manifest_name(agent)).stat().st_size)
            replay = sum(
                size
                for file, size in new.items()
                if file.is_relative_to(checkpoints / SEGMENTS / agent)
                or file.name == f"{agent}_replay_buffer.json"
            )
            after_replay_total[agent] += replay
            row[agent] = {
                "after_bytes": replay,
                "after_s": seconds[f"{agent}.replay"],
                "model_bytes": (folder / f"{agent}.zip").stat().st_size,
                "model_s": seconds[agent],
            }
        if iteration in report:
            before_folder.mkdir(exist_ok=True)
            for agent, model in trainer.models.items():
                path = before_folder / f"{agent}_replay_buffer.pkl"
                start = time.perf_counter()
                model.save_replay_buffer(path)
                row[agent]["before_s"] = time.perf_counter() - start
                row[agent]["before_bytes"] = path.stat().st_size
            shutil.rmtree(before_folder)
            rows[iteration] = row
            print(f"iteration {iteration}: {row}", flush=True)
    disk = sum(_files(checkpoints / SEGMENTS).values())
    start = time.perf_counter()
    loaded = AdversarialTrainer.load(checkpoints, env=task_env(TASK, config), device="cpu")
    load_seconds = time.perf_counter() - start
    identical = all(
        _same(model.replay_buffer, loaded.models[agent].replay_buffer)
        for agent, model in trainer.models.items()
    )
    return {
        "manifest_bytes": manifest_bytes,
        "trained_model_bytes": _trained_model_bytes(trainer, root / "trained"),
        "rows": rows,
        "after_total": dict(after_replay_total),
        "disk": disk,
        "load_s": load_seconds,
        "identical": identical,
        "iterations": iterations,
        "transitions": episodes * horizon,
        "observation": trainer.protagonist.observation_space.shape,
        "actions": {agent: model.action_space.shape for agent, model in trainer.models.items()},
    }


def _trained_model_bytes(trainer: AdversarialTrainer, folder: Path) -> dict[str, int]:
    """Each agent's zip after one gradient step of the actor and the critics (Adam's moments exist)."""
    folder.mkdir()
    sizes = {}
    for agent, model in trainer.models.items():
        model.set_logger(Logger(folder=None, output_formats=[]))  # train() records its losses
        # the actor's first update waits for actor_learning_starts transitions (5000 here)
        model.num_timesteps = max(model.num_timesteps, getattr(model, "actor_learning_starts", 0))
        model.train(gradient_steps=1, batch_size=model.batch_size)
        path = folder / f"{agent}.zip"
        model.save(path)
        sizes[agent] = path.stat().st_size
    return sizes


def _same(a: ReplayBuffer, b: ReplayBuffer) -> bool:
    fields = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
    return (a.pos, a.full) == (b.pos, b.full) and all(
        np.array_equal(getattr(a, name), getattr(b, name)) for name in fields
    )


def notes(result: dict[str, Any], paper_iterations: int = PAPER_ITERATIONS) -> str:
    """The notes under the table, every number from ``result``."""
    n = result["iterations"]
    agents = list(result["actions"])
    first_iteration, first = next(iter(result["rows"].items()))
    scale = paper_iterations / n
    largest = max(agents, key=lambda agent: result["after_total"][agent])
    over_run = f"{result['after_total'][largest] / 1e9:.3f} GB for the {largest} over {n} iterations"
    if n != paper_iterations:
        over_run += f", ~{result['after_total'][largest] * scale / 1e9:.2f} GB scaled to {paper_iterations}"
    protagonist = agents[0]
    observation, action = result["observation"][0], result["actions"][protagonist][0]
    segment = result["transitions"] * (2 * observation + action + 3) * 4
    manifest = result["manifest_bytes"][protagonist]
    manifest_text = f"{manifest[-1] / 1e3:.1f} kB after {n} iterations"
    if n != paper_iterations and n > 1:
        per_segment = (manifest[-1] - manifest[0]) / (n - 1)
        at_paper = manifest[0] + per_segment * (paper_iterations - 1)
        manifest_text += f", ~{at_paper / 1e3:.0f} kB at iteration {paper_iterations} at that rate"
    untrained = ", ".join(f"{first[agent]['model_bytes'] / MB:.1f}" for agent in agents)
    trained = result["trained_model_bytes"]
    trained_text = ", ".join(f"{trained[agent] / MB:.1f}" for agent in agents)
    per_checkpoint = sum(trained.values())
    every = 5
    return "\n".join(
        [
            "Notes (computed from the measurements above):",
            "",
            f"- Targets: under 5 MB per agent at iteration 1 ({first[protagonist]['after_bytes'] / MB:.2f} MB for "
            f"the {protagonist} at iteration {first_iteration}) and under 1 GB per agent over "
            f"{paper_iterations} iterations ({over_run}). A segment holds exactly the iteration's rows "
            f"({result['transitions']:,} x (2 x {observation} + {action} + 3) float32 = {segment / 1e3:.0f} kB "
            f"for the {protagonist}: observation, next observation, action, reward, done, timeout); the "
            f"manifest grows by one line per segment ({manifest_text}).",
            f"- Model zips ({', '.join(agents)}): {untrained} MB untrained (Adam creates its two moment tensors "
            f"per parameter at the first step), {trained_text} MB after one gradient step (saved at the end of "
            "this run), the size of a trained agent's. Written whole at every checkpoint, they are most of "
            f"what a checkpoint writes: {paper_iterations} x {per_checkpoint / MB:.1f} MB = "
            f"{paper_iterations * per_checkpoint / 1e9:.1f} GB per paper run with a checkpoint every iteration, "
            f"{paper_iterations // every} x {per_checkpoint / MB:.1f} MB = "
            f"{paper_iterations // every * per_checkpoint / 1e9:.1f} GB with `checkpoint_every: {every}`; "
            "one copy stays.",
            "- The seconds vary with the page cache and the other work on the machine (see the load "
            "average above); the bytes do not.",
            "",
        ]
    )


def markdown(result: dict[str, Any], command: str) -> str:
    agents = list(result["actions"])
    lines = [
        "# Checkpoint cost: WalkerRun, buffer_size 1e6 (QARL + UACER, K = 5, 3 x 256)",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {cpu_model()}, torch {th.__version__}, one thread, 1-minute load average "
        f"{result['load'][0]:.1f} before and {result['load'][1]:.1f} after the run; the checkpoint folder on the "
        "local disk (a shared filesystem changes the seconds, not the bytes).",
        "",
        f"Synthetic fill (see the script): {result['transitions']:,} transitions per agent and iteration "
        f"(5 episodes x 500 steps), observations {result['observation']}, actions "
        + ", ".join(f"{agent} {shape}" for agent, shape in result["actions"].items())
        + f"; {result['iterations']} iterations, a checkpoint after each.",
        "",
        "Per agent and checkpoint (MB = 1e6 bytes). before: SB3's `save_replay_buffer` pickle (format 1);"
        " after: the new segments + manifest (format 2); models: the SB3 zip, the same in both.",
        "",
        "| iteration | transitions stored | agent | replay before MB | s | replay after MB | s | model MB | s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for iteration, row in result["rows"].items():
        for agent in agents:
            cell = row[agent]
            lines.append(
                f"| {iteration} | {row['stored']:,} | {agent} | {cell['before_bytes'] / MB:.1f} | "
                f"{cell['before_s']:.2f} | {cell['after_bytes'] / MB:.3f} | {cell['after_s']:.3f} | "
                f"{cell['model_bytes'] / MB:.1f} | {cell['model_s']:.2f} |"
            )
    n = result["iterations"]
    first = next(iter(result["rows"].values()))
    lines += ["", f"Replay-buffer bytes written over the {n} iterations, per agent:", ""]
    for agent in agents:
        before = first[agent]["before_bytes"] * n  # the pickle's size does not depend on the fill
        lines.append(
            f"- {agent}: after {result['after_total'][agent] / MB:.1f} MB, before {before / 1e9:.1f} GB "
            f"({n} x {first[agent]['before_bytes'] / MB:.1f} MB)"
        )
    lines += [
        "",
        f"Segments on disk after iteration {n} (both agents): {result['disk'] / MB:.1f} MB. Loading the newest "
        f"checkpoint took {result['load_s']:.1f} s; its replay buffers equal the in-memory ones bit for bit: "
        f"{result['identical']}.",
        "",
        notes(result),
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=200)
    parser.add_argument("--report", type=int, nargs="+", default=[1, 10, 100, 200])
    parser.add_argument("--root", type=Path, default=None, help="scratch folder (default: a temporary one)")
    parser.add_argument("--output", type=Path, default=None, help="write the Markdown table here")
    args = parser.parse_args()
    th.set_num_threads(1)
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(dir=args.root) as scratch:
        result = run(args.iterations, [i for i in args.report if i <= args.iterations], Path(scratch))
    result["load"] = (load_before, os.getloadavg()[0])
    command = shlex.join(["python", *sys.argv])
    text = markdown(result, command)
    print(text)
    if args.output is not None:
        args.output.write_text(text)


if __name__ == "__main__":
    main()
