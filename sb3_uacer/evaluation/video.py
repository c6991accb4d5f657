"""Frames of a protagonist against an adversary, and the video file: ``python -m sb3_uacer video``'s engine.

Each frame shows the task after one control step with the force the adversary applied during that step
drawn as a red arrow on each pushed body (length proportional to the force, full length at
``max_force``), and the step and the protagonist's return so far in the top-left corner. MuJoCo tasks
are drawn by MuJoCo's own renderer (the arrows are scene geoms added with ``mjv_initGeom`` /
``mjv_connector``), headless through EGL or OSMesa as ``sb3_uacer.envs`` picks; Pendulum is drawn with
Pillow (Gymnasium's renderer needs pygame), so it needs no OpenGL. MP4 is written with imageio-ffmpeg's
bundled ffmpeg, GIF (Pillow) where that is missing: ``pip install "sb3-uacer[video]"`` has both.
"""

from __future__ import annotations

import io
import math
import os
import sys
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from sb3_uacer.common.files import publish, share_like_open, write_atomic
from sb3_uacer.envs import AdversarialEnv
from sb3_uacer.envs.pendulum import AdversarialPendulumEnv
from sb3_uacer.envs.temperature import TemperatureEnv

try:
    import mujoco
except ModuleNotFoundError:  # a core install (no MuJoCo extra): Pendulum's frames need no MuJoCo
    mujoco = None

if TYPE_CHECKING:
    from sb3_uacer.envs.mujoco_base import MujocoAdversarialEnv

ARROW_RGBA = (0.9, 0.1, 0.1, 1.0)
ARROW_RGB = (230, 26, 26)
ARROW_LENGTH = 0.3
"""The arrow of a force of ``max_force`` in one component, as a fraction of the model's extent (MuJoCo)."""
_OPENGL_HELP = (
    "MuJoCo renders through OpenGL: install EGL (a GPU driver, or Mesa's libegl1 and libgl1-mesa-dri) or "
    "OSMesa (libosmesa6), and set MUJOCO_GL=egl or MUJOCO_GL=osmesa before Python starts"
)


class NoOpenGLError(RuntimeError):
    """MuJoCo cannot create an OpenGL context on this machine, so MuJoCo tasks cannot be rendered."""


class FrameRenderer(Protocol):
    def frame(self, observation: np.ndarray, force: np.ndarray, text: str) -> np.ndarray:
        """An RGB ``(height, width, 3)`` uint8 frame of the current state with ``force`` drawn on it."""

    def close(self) -> None: ...


def _font(height: int) -> Any:
    from PIL import ImageFont

    return ImageFont.load_default(size=max(8, height // 24))


def _draw_text(image: Any, text: str) -> None:
    """``text`` in white on a black box in the top-left corner of the PIL ``image``."""
    from PIL import ImageDraw

    if not text:
        return
    draw = ImageDraw.Draw(image)
    font = _font(image.height)
    *_, right, bottom = draw.multiline_textbbox((4, 2), text, font=font)
    draw.rectangle((0, 0, right + 4, bottom + 3), fill=(0, 0, 0))
    draw.multiline_text((4, 2), text, fill=(255, 255, 255), font=font)


def _with_text(pixels: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image

    image = Image.fromarray(pixels)
    _draw_text(image, text)
    return np.asarray(image)


def check_opengl() -> None:
    """Render one tiny MuJoCo scene, or raise ``NoOpenGLError`` saying why none can be rendered here."""
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>")
    renderer = _mujoco_renderer(model, 8, 8)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    renderer.update_scene(data)
    renderer.render()
    renderer.close()


def _loaded_backend() -> str:
    """The OpenGL backend MuJoCo loaded (``egl``, ``osmesa``, ``glfw``; ``disable``): it reads ``MUJOCO_GL`` once,
    when it is first imported."""
    context = getattr(mujoco, "GLContext", None)
    return "disable" if context is None else context.__module__.rpartition(".")[2]


def _mujoco_renderer(model: Any, width: int, height: int) -> Any:
    """A ``mujoco.Renderer`` of ``width`` x ``height`` (the offscreen buffer grown to fit), or ``NoOpenGLError``."""
    backend, requested = _loaded_backend(), os.environ.get("MUJOCO_GL", "")
    if backend == "disable":
        raise NoOpenGLError(
            f"no OpenGL backend: MuJoCo loaded none (MUJOCO_GL={requested!r}; sb3_uacer.envs sets 'disable' on a "
            f"headless machine with neither libEGL nor libOSMesa); {_OPENGL_HELP}"
        )
    late = ""
    if requested and requested.lower() != backend:
        late = (
            f" (MUJOCO_GL is {requested!r}, but MuJoCo was imported before it was set: import sb3_uacer before "
            "mujoco, or set MUJOCO_GL before Python starts)"
        )
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as error:  # each backend fails in its own way (ImportError, FatalError, EGL errors)
        raise NoOpenGLError(
            f"MuJoCo could not create an OpenGL context with its {backend} backend{late}: "
            f"{type(error).__name__}: {error}; {_OPENGL_HELP}"
        ) from error


class MujocoFrames:
    """Frames of a MuJoCo task from its first camera (the free camera if it has none), with force arrows.

    Each body's components (one per axis of ``force_axes``, x and z by default) push it at its centre
    of mass, as ``MujocoAdversarialEnv`` applies them; the arrow starts there and points along the force.
    """

    def __init__(self, env: MujocoAdversarialEnv, width: int, height: int) -> None:
        self.env = env
        self.renderer = _mujoco_renderer(env.model, width, height)
        from sb3_uacer.envs.mujoco_base import FORCE_AXES  # with MuJoCo only, as this class

        self._body_ids = [mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_BODY, body) for body in env.bodies]
        self._columns = [FORCE_AXES[axis] for axis in env.force_axes]
        if env.model.ncam > 0:
            self._camera: Any = 0
        else:
            self._camera = mujoco.MjvCamera()
            mujoco.mjv_defaultFreeCamera(env.model, self._camera)
        extent = float(env.model.stat.extent)
        self._length = ARROW_LENGTH * extent
        self._width = 0.012 * extent

    def _add_arrows(self, force: np.ndarray) -> None:
        scene, data = self.renderer.scene, self.env.data
        scale = self._length / self.env.max_force if self.env.max_force > 0 else 0.0
        for body, components in zip(self._body_ids, force.reshape(len(self._body_ids), -1), strict=True):
            if not components.any() or scene.ngeom >= scene.maxgeom:
                continue
            vector = np.zeros(3)
            vector[self._columns] = components
            start = data.xipos[body].astype(np.float64)
            end = start + scale * vector
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(
                geom,
                mujoco.mjtGeom.mjGEOM_ARROW,
                np.zeros(3),
                np.zeros(3),
                np.eye(3).ravel(),
                np.array(ARROW_RGBA, dtype=np.float32),
            )
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, self._width, start, end)
            scene.ngeom += 1

    def frame(self, observation: np.ndarray, force: np.ndarray, text: str) -> np.ndarray:
        self.renderer.update_scene(self.env.data, camera=self._camera)
        self._add_arrows(force)
        return _with_text(self.renderer.render(), text)

    def close(self) -> None:
        self.renderer.close()


class PendulumFrames:
    """Frames of the adversarial Pendulum drawn with Pillow: the rod (to scale with its ``length``
    parameter) and the disturbance torque as an arrow tangent to the tip."""

    def __init__(self, env: AdversarialPendulumEnv, width: int, height: int) -> None:
        self.env = env
        self.size = (width, height)
        self._scale = min(width, height) / (2 * 2.2)  # Gymnasium's Pendulum view: [-2.2, 2.2] in both axes

    def frame(self, observation: np.ndarray, force: np.ndarray, text: str) -> np.ndarray:
        from PIL import Image, ImageDraw

        image = Image.new("RGB", self.size, (255, 255, 255))
        draw = ImageDraw.Draw(image)
        cos, sin = float(observation[0]), float(observation[1])  # theta = 0 is upright
        cx, cy = self.size[0] / 2, self.size[1] / 2
        rod = float(self.env.physics_parameter("length").get()) * self._scale
        tip = (cx - rod * sin, cy - rod * cos)  # screen y points down
        thickness = max(1, round(0.2 * self._scale))
        draw.line((cx, cy, *tip), fill=(204, 77, 77), width=thickness)
        for (x, y), radius in (((cx, cy), 0.05), (tip, 0.1)):
            r = max(1.0, radius * self._scale)
            draw.ellipse((x - r, y - r, x + r, y + r), fill=(0, 0, 0) if radius < 0.1 else (204, 77, 77))
        torque = float(force[0]) / self.env.max_force if self.env.max_force > 0 else 0.0
        if torque != 0:
            length = 0.8 * self._scale * torque  # a positive torque turns theta up: counter-clockwise
            end = (tip[0] - length * cos, tip[1] + length * sin)
            _arrow(draw, tip, end, max(1, thickness // 2))
        _draw_text(image, text)
        return np.asarray(image)

    def close(self) -> None:
        pass


def _arrow(draw: Any, start: tuple[float, float], end: tuple[float, float], width: int) -> None:
    dx, dy = end[0] - start[0], end[1] - start[1]
    length = math.hypot(dx, dy)
    head = min(length, 4.0 * width + 3.0)
    ux, uy = dx / length, dy / length
    base = (end[0] - head * ux, end[1] - head * uy)
    draw.line((*start, *base), fill=ARROW_RGB, width=width)
    half = head / 2
    draw.polygon(
        [end, (base[0] - half * uy, base[1] + half * ux), (base[0] + half * uy, base[1] - half * ux)],
        fill=ARROW_RGB,
    )


def frame_renderer(env: AdversarialEnv, width: int, height: int) -> FrameRenderer:
    """The frame renderer of ``env``'s task (through QARL's ``TemperatureEnv``)."""
    task = env.env if isinstance(env, TemperatureEnv) else env
    mujoco_base = sys.modules.get("sb3_uacer.envs.mujoco_base")  # imported once a MuJoCo task is made
    if mujoco_base is not None and isinstance(task, mujoco_base.MujocoAdversarialEnv):
        return MujocoFrames(task, width, height)
    if isinstance(task, AdversarialPendulumEnv):
        return PendulumFrames(task, width, height)
    raise ValueError(f"no video renderer for {type(task).__name__}: MuJoCo tasks and Pendulum have one")


def episode_frames(
    env: AdversarialEnv,
    protagonist: Any,
    adversary: Any | None,
    renderer: FrameRenderer,
    n_episodes: int = 1,
    seed: int = 0,
    max_steps: int | None = None,
    deterministic: bool = True,
    label: str = "",
    returns: list[float] | None = None,
) -> Iterator[np.ndarray]:
    """The frames of ``n_episodes`` episodes (reset seeds ``seed``, ``seed + 1``, ...), ``steps + 1`` each.

    The first frame of an episode is the reset state (no force); each later one the state after a
    step, with the force applied during it. Episodes end as the task ends them, or after ``max_steps``.
    Each episode's undiscounted return is appended to ``returns``.
    """
    zero = np.zeros(env.adversary_action_space.shape, dtype=np.float32)
    suffix = f"\n{label}" if label else ""
    for episode in range(n_episodes):
        observation, _ = env.reset(seed=seed + episode)
        total, step, done = 0.0, 0, False
        yield renderer.frame(observation, zero, f"step 0  return 0.0{suffix}")
        while not done and (max_steps is None or step < max_steps):
            action = protagonist.predict(observation, deterministic=deterministic)[0]
            push = (
                zero if adversary is None else adversary.predict(observation, deterministic=deterministic)[0]
            )
            observation, reward, terminated, truncated, _ = env.step(action, push)
            step, total, done = step + 1, total + reward, terminated or truncated
            force = np.clip(push, -1.0, 1.0) * env.max_force
            yield renderer.frame(observation, force, f"step {step}  return {total:.1f}{suffix}")
        if returns is not None:
            returns.append(total)


def _ffmpeg_available() -> bool:
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return False
    return True


def write_video(frames: Iterable[np.ndarray], path: str | Path, fps: float) -> tuple[Path, int]:
    """Write ``frames`` to ``path`` (``.mp4`` or ``.gif``); returns the path written and the frame count.

    An ``.mp4`` becomes a ``.gif`` beside it when imageio-ffmpeg (with its ffmpeg) is not installed.
    MP4 frames are streamed to ffmpeg; a GIF is assembled in memory (one byte per pixel) by Pillow.
    """
    path = Path(path)
    if path.suffix.lower() not in (".mp4", ".gif"):
        raise ValueError(f"the video file must end in .mp4 or .gif, got {str(path)!r}")
    if not (isinstance(fps, int | float) and math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a number > 0, got {fps!r}")
    if path.suffix.lower() == ".mp4" and not _ffmpeg_available():
        path = path.with_suffix(".gif")
        print(f"imageio-ffmpeg is not installed (pip install 'sb3-uacer[video]'): writing a GIF, {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = iter(frames)
    first = next(frames, None)
    if first is None:
        raise ValueError("no frames to write")
    count = 1
    if path.suffix.lower() == ".mp4":
        import imageio_ffmpeg

        height, width = first.shape[:2]
        # ffmpeg writes a file of its own beside the video, renamed into place once complete: an interrupted
        # run leaves the previous video (ffmpeg's -y truncated it at once), and the next run removes the rest
        for stale in path.parent.glob(f".{path.name}.*.partial.mp4"):
            stale.unlink(missing_ok=True)
        descriptor, partial = tempfile.mkstemp(
            dir=path.parent, prefix=f".{path.name}.", suffix=".partial.mp4"
        )
        os.close(descriptor)
        try:
            writer = imageio_ffmpeg.write_frames(partial, (width, height), fps=fps, macro_block_size=2)
            writer.send(None)
            try:
                writer.send(np.ascontiguousarray(first))
                for frame in frames:
                    writer.send(np.ascontiguousarray(frame))
                    count += 1
            finally:
                writer.close()
            share_like_open(partial)
            publish(partial, path)
        except BaseException:
            Path(partial).unlink(missing_ok=True)
            raise
        return path, count
    from PIL import Image

    rest = []
    for frame in frames:
        rest.append(Image.fromarray(frame).quantize(colors=255))
    count += len(rest)
    # Pillow merges identical consecutive frames; the step counter in the corner keeps every frame distinct.
    gif = io.BytesIO()
    Image.fromarray(first).quantize(colors=255).save(
        gif, format="GIF", save_all=True, append_images=rest, duration=1000.0 / fps, loop=0
    )
    write_atomic(path, gif.getvalue())
    return path, count
