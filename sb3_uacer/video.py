"""``python -m sb3_uacer video RUN_DIR``: a video of a run's final protagonist against its final adversary.

Each frame shows the task after one control step, the force the adversary applied during that step as
a red arrow on each pushed body (its length proportional to the force, full length at the task's
max_force), and the step and the protagonist's return so far in the top-left corner. Actions are the
policies' means (--stochastic samples them); QARL's temperature in the observation is 0, as in
evaluation. --no-adversary switches the force off; --physics NAME=VALUE sets a physics parameter (as
sb3_uacer.envs.perturb takes it; the robustness grid's axes are listed below).

MuJoCo tasks are drawn by MuJoCo's renderer, headless through EGL or OSMesa as sb3_uacer.envs picks
(MUJOCO_GL): without either the command says so and exits with status 1. Pendulum is drawn with Pillow
and needs no OpenGL. The MP4 is written by imageio-ffmpeg's ffmpeg; without imageio-ffmpeg, a GIF
(pip install "sb3-uacer[video]" has both). The frames and the file: sb3_uacer.evaluation.video.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
from collections.abc import Iterable, Mapping
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sb3_uacer.common.checks import check_count, is_integer
from sb3_uacer.envs import ROBUSTNESS_GRIDS, perturb
from sb3_uacer.evaluation.video import NoOpenGLError, episode_frames, frame_renderer, write_video
from sb3_uacer.experiment import ALGOS, task_env


@dataclass(frozen=True)
class VideoResult:
    """What ``make_video`` wrote: the file, its frame count and rate, and each episode's return."""

    path: Path
    n_frames: int
    fps: float
    returns: list[float] = field(default_factory=list)


def parse_physics(assignments: Iterable[str]) -> dict[str, float]:
    """``["mass:torso=5", "friction=0.1"]`` as ``{"mass:torso": 5.0, "friction": 0.1}``."""
    values: dict[str, float] = {}
    for assignment in assignments:
        name, sep, raw = assignment.rpartition("=")
        try:
            value = float(raw)
        except ValueError:
            value = math.nan
        if not sep or not name or not math.isfinite(value):
            raise ValueError(
                f"--physics expects NAME=NUMBER (e.g. mass:torso=5.0 or friction=0.1), got {assignment!r}"
            )
        values[name] = value
    return values


def load_run(
    run_dir: str | Path, adversary: bool = True, device: str = "cpu"
) -> tuple[dict[str, Any], Any, Any | None]:
    """The run's ``config.json``, its final protagonist and, if asked for and trained, its final adversary."""
    run_dir = Path(run_dir)
    meta_path = run_dir / "config.json"
    if not meta_path.is_file():
        raise FileNotFoundError(f"{meta_path} not found: RUN_DIR must be a run folder written by training")
    meta = json.loads(meta_path.read_text())
    algo = ALGOS[meta["config"]["algo"]]
    protagonist_path = run_dir / "protagonist.zip"
    if not protagonist_path.is_file():
        raise FileNotFoundError(
            f"{protagonist_path} not found: the run has not finished (its checkpoint/ holds the latest iteration)"
        )
    protagonist = algo.load(protagonist_path, device=device)
    adversary_path = run_dir / "adversary.zip"
    opponent = algo.load(adversary_path, device=device) if adversary and adversary_path.is_file() else None
    return meta, protagonist, opponent


def default_path(run_dir: str | Path, adversary: bool, physics: Mapping[str, float]) -> Path:
    """``RUN_DIR/video[_no_adversary][_<name>-<value>...].mp4``."""
    name = "video" + ("" if adversary else "_no_adversary")
    name += "".join(f"_{key.replace(':', '-')}-{value:g}" for key, value in physics.items())
    return Path(run_dir) / f"{name}.mp4"


def make_video(
    run_dir: str | Path,
    out: str | Path | None = None,
    n_episodes: int = 1,
    adversary: bool = True,
    physics: Mapping[str, float] | None = None,
    seed: int = 0,
    max_steps: int | None = None,
    width: int = 640,
    height: int = 480,
    fps: float | None = None,
    deterministic: bool = True,
) -> VideoResult:
    """Render the run's final protagonist against its final adversary (``adversary=False``: no force),
    with the model perturbed by ``physics`` (names as ``sb3_uacer.envs.perturb`` takes them); write ``out``.

    QARL's temperature in the observation is 0, as in evaluation. ``fps`` defaults to the task's control rate.
    """
    n_episodes = check_count("n_episodes", n_episodes)
    width, height = check_count("width", width), check_count("height", height)
    if max_steps is not None and (not is_integer(max_steps) or max_steps < 1):
        raise ValueError(f"max_steps must be an integer >= 1 or None, got {max_steps!r}")
    max_steps = None if max_steps is None else int(max_steps)
    if importlib.util.find_spec("PIL") is None:
        raise ImportError("the video command draws its frames with Pillow: pip install 'sb3-uacer[video]'")
    physics = dict(physics or {})
    meta, protagonist, opponent = load_run(run_dir, adversary)
    if adversary and opponent is None:
        print(f"{run_dir} has no adversary.zip (method {meta['config']['method']!r}): no force is applied")
    env = task_env(meta["task"], meta["config"])()
    out = default_path(run_dir, adversary, physics) if out is None else Path(out)
    label = " ".join(["no adversary"] * (opponent is None) + [f"{k}={v:g}" for k, v in physics.items()])
    returns: list[float] = []
    with ExitStack() as stack:
        stack.callback(env.close)
        stack.enter_context(perturb(env, physics))
        renderer = frame_renderer(env, width, height)
        stack.callback(renderer.close)
        frames = episode_frames(
            env,
            protagonist,
            opponent,
            renderer,
            n_episodes,
            seed,
            max_steps,
            deterministic,
            label,
            returns,
        )
        fps = float(fps if fps is not None else env.metadata.get("render_fps", 30))
        path, count = write_video(frames, out, fps)
    return VideoResult(path, count, fps, returns)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``video`` command's arguments (``python -m sb3_uacer video -h``)."""
    parser.add_argument("run_dir", type=Path, help="a run folder written by training (config.json, *.zip)")
    parser.add_argument("--episodes", type=int, default=1, help="episodes, one after the other (default 1)")
    parser.add_argument(
        "--out", type=Path, default=None, help="an .mp4 or .gif file (default RUN_DIR/video*.mp4)"
    )
    parser.add_argument("--no-adversary", action="store_true", help="no force: the protagonist alone")
    parser.add_argument(
        "--physics",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a physics parameter (repeatable), a name that sb3_uacer.envs.perturb takes, e.g. an axis of "
        "the task's robustness grid: "
        + "; ".join(f"{task} {grid.rows}, {grid.columns}" for task, grid in ROBUSTNESS_GRIDS.items()),
    )
    parser.add_argument("--seed", type=int, default=0, help="reset seed of the first episode")
    parser.add_argument("--max-steps", type=int, default=None, help="end each episode after this many steps")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--fps", type=float, default=None, help="default: the task's control rate")
    parser.add_argument("--stochastic", action="store_true", help="sample actions instead of the means")
    parser.set_defaults(parser=parser)


def run_command(args: argparse.Namespace) -> VideoResult:
    """Run the ``video`` command; bad arguments and missing OpenGL end the program with a clear message."""
    parser = args.parser
    try:
        result = make_video(
            args.run_dir,
            args.out,
            args.episodes,
            not args.no_adversary,
            parse_physics(args.physics),
            args.seed,
            args.max_steps,
            args.width,
            args.height,
            args.fps,
            not args.stochastic,
        )
    except (NoOpenGLError, ImportError) as error:
        parser.exit(1, f"error: {error}\n")
    except (ValueError, FileNotFoundError) as error:
        parser.exit(2, f"error: {error}\n")
    returns = ", ".join(f"{value:.1f}" for value in result.returns)
    print(f"wrote {result.path}: {result.n_frames} frames at {result.fps:g} fps; episode returns {returns}")
    return result


def main(argv: list[str] | None = None) -> VideoResult:
    parser = argparse.ArgumentParser(
        prog="python -m sb3_uacer video",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_arguments(parser)
    return run_command(parser.parse_args(argv))
