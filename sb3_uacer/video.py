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

from sb3_uacer.adversarial import METHODS
from sb3_uacer.common.checks import check_count, is_integer
from sb3_uacer.envs import ROBUSTNESS_GRIDS, TASKS, perturb
from sb3_uacer.evaluation.video import NoOpenGLError, episode_frames, frame_renderer, write_video
from sb3_uacer.experiment import ALGOS, at_least, check_output_folder, os_error_text, task_env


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


def _read_meta(meta_path: Path) -> dict[str, Any]:
    """A run's ``config.json``: a JSON object whose config is one, with an algo of ``ALGOS``; a ValueError
    names the file, the key and what is allowed (``_check_meta`` checks the rest)."""
    try:
        meta = json.loads(meta_path.read_text())
    except ValueError as error:  # also a file that is not text
        raise ValueError(f"{meta_path}: not a run's config.json: not valid JSON ({error})") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("config"), dict):
        got = meta.get("config") if isinstance(meta, dict) else meta
        raise ValueError(
            f"{meta_path}: not a run's config.json: expected a JSON object whose config is an object, "
            f"got {'config ' if isinstance(meta, dict) else ''}{json.dumps(got)[:80]}"
        )
    _check_choice(meta_path, "config.algo", meta["config"].get("algo"), ALGOS)
    return meta


def _check_choice(meta_path: Path, key: str, value: Any, allowed: Iterable[str]) -> None:
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{meta_path}: {key} must be one of {', '.join(sorted(allowed))}, got {value!r}")


def _check_meta(meta_path: Path, meta: dict[str, Any]) -> None:
    """What the commands use of a run's ``config.json`` besides its algo, in place (defaults filled)."""
    config = meta["config"]
    _check_choice(meta_path, "task", meta.get("task"), TASKS)
    _check_choice(meta_path, "config.method", config.get("method"), METHODS)
    try:
        check_count("seed", meta.get("seed"), minimum=0)  # type: ignore[arg-type]  # checked here
    except ValueError as error:
        raise ValueError(f"{meta_path}: {error}") from None
    for key in ("env_kwargs", "protagonist", "adversary"):
        if not isinstance(config.setdefault(key, {}), dict):
            raise ValueError(
                f"{meta_path}: config.{key} must be an object, got {json.dumps(config[key])[:80]}"
            )


def _load_model(algo: Any, path: Path, device: str) -> Any:
    try:
        return algo.load(path, device=device)
    except Exception as error:  # whatever a torn or foreign file makes SB3's load raise
        problem = " ".join(f"{type(error).__name__}: {error}".split())
        raise ValueError(f"{path}: cannot load it as a {algo.__name__} model ({problem[:300]})") from None


def _check_spaces(meta_path: Path, meta: dict[str, Any], models: dict[str, Any]) -> None:
    """Each model's observation and action spaces against the run's task: a model of another task or
    method (QARL's observation has the temperature) fails here, not inside a rollout or the attack."""
    env = task_env(meta["task"], meta["config"])()
    task = f"the run's task ({meta['task']}, method {meta['config']['method']}, as {meta_path} says)"
    try:
        for name, model in models.items():
            actions = env.protagonist_action_space if name == "protagonist" else env.adversary_action_space
            for what, space in (("observation", env.observation_space), ("action", actions)):
                shape = getattr(getattr(model, f"{what}_space", None), "shape", None)
                if shape != space.shape:
                    raise ValueError(
                        f"{meta_path.parent / name}.zip: its {what}s have shape {shape}, but {task} has "
                        f"{space.shape}: the model is not this run's"
                    )
    finally:
        env.close()


def load_run(
    run_dir: str | Path, adversary: bool = True, device: str = "cpu"
) -> tuple[dict[str, Any], Any, Any | None]:
    """The run's ``config.json``, its final protagonist and, if asked for and trained, its final adversary.

    A missing file is a FileNotFoundError; a config.json that is not a run's, a model that does not load
    or that is not of the run's task is a ValueError naming the file.
    """
    run_dir = Path(run_dir)
    meta_path = run_dir / "config.json"
    if not meta_path.is_file():
        raise FileNotFoundError(f"{meta_path} not found: RUN_DIR must be a run folder written by training")
    meta = _read_meta(meta_path)
    algo = ALGOS[meta["config"]["algo"]]
    protagonist_path = run_dir / "protagonist.zip"
    if not protagonist_path.is_file():
        raise FileNotFoundError(
            f"{protagonist_path} not found: the run has not finished (its checkpoint/ holds the latest iteration)"
        )
    _check_meta(meta_path, meta)
    models = {"protagonist": _load_model(algo, protagonist_path, device)}
    adversary_path = run_dir / "adversary.zip"
    if adversary and adversary_path.is_file():
        models["adversary"] = _load_model(algo, adversary_path, device)
    _check_spaces(meta_path, meta, models)
    return meta, models["protagonist"], models.get("adversary")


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
    out = default_path(run_dir, adversary, physics) if out is None else Path(out)
    check_output_folder(out.parent)  # before the rendering; a ConfigError (a ValueError)
    meta, protagonist, opponent = load_run(run_dir, adversary)
    if adversary and opponent is None:
        print(f"{run_dir} has no adversary.zip (method {meta['config']['method']!r}): no force is applied")
    env = task_env(meta["task"], meta["config"])()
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
    parser.add_argument("--seed", type=at_least(0), default=0, help="reset seed of the first episode")
    parser.add_argument("--max-steps", type=int, default=None, help="end each episode after this many steps")
    parser.add_argument("--width", type=at_least(1), default=640)
    parser.add_argument("--height", type=at_least(1), default=480)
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
    except OSError as error:  # a folder that cannot be written after all, a full disk
        parser.exit(2, f"error: {os_error_text(error)}\n")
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
