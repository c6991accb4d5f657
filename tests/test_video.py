"""``python -m sb3_uacer video``: frame counts, the force drawn only when applied, MP4 and GIF, clear errors."""

import json
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
import torch as th
import yaml
from PIL import Image

from sb3_uacer import experiment, video
from sb3_uacer.__main__ import main
from sb3_uacer.envs import make_shared_env, perturb
from sb3_uacer.evaluation import video as rendering

SIZE = ("--width", "64", "--height", "48")
TINY = {"learning_starts": 10, "batch_size": 8, "policy_kwargs": {"net_arch": [8], "n_critics": 2}}


def _run_folder(folder: Path, task: str, method: str) -> Path:
    """An untrained run in the layout training writes; the adversary's mean action is ~+1 (tanh(3))."""
    entry = {"method": method, "protagonist": TINY, "adversary": TINY}
    if method == "qarl":
        entry["method_kwargs"] = {"performance_lower_bound": -400.0}
        entry["adversary"] = {**TINY, "ent_coef": "observation"}
    folder.mkdir(parents=True)
    (folder / "run.yml").write_text(yaml.safe_dump({task: entry}))
    config = experiment.load_config(folder / "run.yml", task)
    trainer = experiment.build_trainer(config, task, seed=0, device="cpu")
    (folder / "config.json").write_text(json.dumps({"task": task, "seed": 0, "config": config}))
    if trainer.adversary is not None:
        with th.no_grad():
            trainer.adversary.actor.mu.bias.fill_(3.0)
    for agent, model in trainer.models.items():
        model.save(folder / f"{agent}.zip")
    return folder


@pytest.fixture(scope="module")
def pendulum_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _run_folder(tmp_path_factory.mktemp("video") / "pendulum", "Pendulum", "qarl")


def _frames(
    run: Path, physics: dict | None = None, adversary: bool = True, steps: int = 3, size: tuple = (160, 120)
) -> list[np.ndarray]:
    meta, protagonist, opponent = video.load_run(run, adversary)
    env = experiment.task_env(meta["task"], meta["config"])()
    with perturb(env, physics or {}):
        renderer = rendering.frame_renderer(env, *size)
        frames = list(rendering.episode_frames(env, protagonist, opponent, renderer, 1, 0, steps))
    renderer.close()
    return frames


def _below_text(frame: np.ndarray) -> np.ndarray:
    """The rows under the black box of the corner text (the step and the return differ between runs)."""
    return frame[(frame[:, 0] == 0).all(axis=-1).argmin() :]


def _red(frame: np.ndarray) -> np.ndarray:
    """Where the frame has the arrow's colour."""
    return (np.abs(frame.astype(int) - rendering.ARROW_RGB).max(axis=-1) < 10).nonzero()


def test_pendulum_mp4_has_one_frame_per_step_and_reset(pendulum_run, tmp_path, capsys):
    out = tmp_path / "pendulum.mp4"
    main(["video", str(pendulum_run), "--episodes", "2", "--max-steps", "4", "--out", str(out), *SIZE])
    assert imageio_ffmpeg.count_frames_and_secs(str(out))[0] == 2 * (4 + 1)
    assert f"wrote {out}: 10 frames at 20 fps" in capsys.readouterr().out  # real time: a step is 0.05 s


def test_pendulum_force_on_vs_off(pendulum_run, tmp_path):
    pushed = video.main([str(pendulum_run), "--max-steps", "5", "--out", str(tmp_path / "on.mp4"), *SIZE])
    alone = video.main([str(pendulum_run), "--max-steps", "5", "--no-adversary", *SIZE])
    assert alone.path == pendulum_run / "video_no_adversary.mp4"
    assert pushed.returns != alone.returns  # the force acts on the dynamics
    with_force, without = _frames(pendulum_run), _frames(pendulum_run, adversary=False)
    assert len(with_force) == len(without) == 4
    assert np.array_equal(with_force[0], without[0])  # the same reset, no force yet
    for frame_with, frame_without in zip(with_force[1:], without[1:], strict=True):
        assert len(_red(frame_with)[0]) > 0 and len(_red(frame_without)[0]) == 0


@pytest.mark.parametrize(("torque", "side"), [(0.5, -1), (-0.5, 1)])
def test_pendulum_arrow_points_along_the_torque(torque, side):
    """Upright (theta = 0) a positive torque turns the pendulum counter-clockwise: its arrow points left."""
    env = make_shared_env("Pendulum")
    renderer = rendering.PendulumFrames(env, 200, 200)
    upright = np.array([1.0, 0.0, 0.0], dtype=np.float32)
    assert len(_red(renderer.frame(upright, np.zeros(1), ""))[0]) == 0
    _, columns = _red(renderer.frame(upright, np.array([torque]), ""))
    assert np.sign(columns.mean() - 100) == side


def test_physics_perturbation_changes_the_pendulum(pendulum_run, capsys):
    nominal = video.main([str(pendulum_run), "--max-steps", "5", *SIZE])
    longer = video.main([str(pendulum_run), "--max-steps", "5", "--physics", "length=1.5", *SIZE])
    assert nominal.path == pendulum_run / "video.mp4"
    assert longer.path == pendulum_run / "video_length-1.5.mp4" and longer.path.is_file()
    assert longer.returns != nominal.returns
    nominal_frame, longer_frame = (
        _frames(pendulum_run, steps=0)[0],
        _frames(pendulum_run, {"length": 1.5}, steps=0)[0],
    )
    assert not np.array_equal(nominal_frame, longer_frame)  # the rod is drawn to scale


def test_gif_without_ffmpeg(pendulum_run, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(rendering, "_ffmpeg_available", lambda: False)
    main(
        [
            "video",
            str(pendulum_run),
            "--max-steps",
            "5",
            "--no-adversary",
            "--out",
            str(tmp_path / "v.mp4"),
            *SIZE,
        ]
    )
    with Image.open(tmp_path / "v.gif") as gif:
        assert gif.n_frames == 6
    assert "writing a GIF" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (
            ["--physics", "mass"],
            "--physics expects NAME=NUMBER (e.g. mass:torso=5.0 or friction=0.1), got 'mass'",
        ),
        (["--physics", "mass=heavy"], "got 'mass=heavy'"),
        (
            ["--physics", "torso=2"],
            "Pendulum: unknown physics parameter 'torso'; use one of ['mass', 'length', 'gravity']",
        ),
        (["--physics", "length=0"], "physics parameter 'length' must be > 0, got 0.0"),
        (["--out", "v.avi"], "the video file must end in .mp4 or .gif, got 'v.avi'"),
        (["--episodes", "0"], "n_episodes must be an integer >= 1, got 0"),
        (["--max-steps", "0"], "max_steps must be an integer >= 1 or None, got 0"),
    ],
)
def test_bad_arguments(pendulum_run, capsys, arguments, message):
    with pytest.raises(SystemExit) as exit_info:
        main(["video", str(pendulum_run), *arguments])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_missing_run_files(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["video", str(tmp_path)])
    assert f"{tmp_path / 'config.json'} not found: RUN_DIR must be a run folder" in capsys.readouterr().err


@pytest.fixture(scope="module")
def cartpole_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _run_folder(tmp_path_factory.mktemp("video") / "cartpole", "CartpoleSwingup", "rarl")


def test_no_opengl_is_reported(cartpole_run, monkeypatch, capsys):
    """A MuJoCo run where MuJoCo loaded no OpenGL backend (MUJOCO_GL=disable: no EGL or OSMesa) exits saying so."""
    monkeypatch.setenv("MUJOCO_GL", "disable")
    monkeypatch.delattr(rendering.mujoco, "GLContext")  # what `import mujoco` leaves under MUJOCO_GL=disable
    with pytest.raises(SystemExit) as exit_info:
        main(["video", str(cartpole_run), *SIZE])
    assert exit_info.value.code == 1
    error = capsys.readouterr().err
    assert "error: no OpenGL backend: MuJoCo loaded none (MUJOCO_GL='disable'" in error
    assert "MUJOCO_GL=osmesa" in error


def test_context_failure_names_the_backend_mujoco_loaded(monkeypatch):
    """MuJoCo reads MUJOCO_GL once, at import: a variable set later is named as not in effect."""

    def no_context(*args, **kwargs):
        raise rendering.mujoco.FatalError("gladLoadGL error")

    monkeypatch.setattr(rendering, "_loaded_backend", lambda: "glfw")
    monkeypatch.setattr(rendering.mujoco, "Renderer", no_context)
    monkeypatch.setenv("MUJOCO_GL", "egl")
    with pytest.raises(rendering.NoOpenGLError) as error:
        rendering.check_opengl()
    assert str(error.value).startswith(
        "MuJoCo could not create an OpenGL context with its glfw backend (MUJOCO_GL is 'egl', but MuJoCo was "
        "imported before it was set: import sb3_uacer before mujoco, or set MUJOCO_GL before Python starts): "
        "FatalError: gladLoadGL error; MuJoCo renders through OpenGL"
    )


@pytest.fixture(scope="module")
def opengl() -> None:
    try:
        rendering.check_opengl()
    except rendering.NoOpenGLError as error:
        pytest.skip(str(error))


def test_dm_control_video(opengl, cartpole_run, capsys):
    main(["video", str(cartpole_run), "--episodes", "2", "--max-steps", "3", *SIZE])
    assert imageio_ffmpeg.count_frames_and_secs(str(cartpole_run / "video.mp4"))[0] == 2 * (3 + 1)
    assert "8 frames at 100 fps" in capsys.readouterr().out
    with_force = _frames(cartpole_run, steps=2, size=(64, 48))
    without = _frames(cartpole_run, adversary=False, steps=2, size=(64, 48))
    assert np.array_equal(with_force[0], without[0])
    for frame_with, frame_without in zip(with_force[1:], without[1:], strict=True):
        assert not np.array_equal(_below_text(frame_with), _below_text(frame_without))


def test_mujoco_arrow_only_with_force(opengl):
    """At one state the frame with no force is MuJoCo's plain frame; a force adds the arrow."""
    env = make_shared_env("CartpoleSwingup")
    observation, _ = env.reset(seed=0)
    renderer = rendering.MujocoFrames(env, 64, 48)
    renderer.renderer.update_scene(env.data, camera=0)
    plain = renderer.renderer.render()
    without = renderer.frame(observation, np.zeros(2), "")
    pushed = renderer.frame(observation, np.array([env.max_force, 0.0]), "")
    renderer.close()
    assert np.array_equal(without, plain)
    assert not np.array_equal(pushed, plain)


def test_mujoco_arrow_follows_the_force_axes(opengl):
    """A force along y alone (towards the camera on cartpole) draws a different arrow than along x."""
    env = make_shared_env("CartpoleSwingup", force_axes=("x", "y", "z"))
    observation, _ = env.reset(seed=0)
    renderer = rendering.MujocoFrames(env, 64, 48)
    along_x = renderer.frame(observation, np.array([env.max_force, 0.0, 0.0]), "")
    along_y = renderer.frame(observation, np.array([0.0, env.max_force, 0.0]), "")
    renderer.close()
    assert not np.array_equal(along_x, along_y)


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_an_interrupted_video_leaves_the_previous_one_whole(tmp_path, suffix: str) -> None:
    """ffmpeg's -y truncated the old file at once; a kill left a few bytes nothing could play."""
    frames = [np.full((16, 16, 3), value, dtype=np.uint8) for value in (0, 80, 160)]
    path, _ = rendering.write_video(frames, tmp_path / f"v{suffix}", fps=10)
    before = path.read_bytes()

    def interrupted():
        yield frames[0]
        yield frames[1]
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        rendering.write_video(interrupted(), path, fps=10)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no partial file left
