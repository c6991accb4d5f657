"""What the MuJoCo backends share: the adversary's force on named bodies and named model parameters.

Both dm_control and Gymnasium's MuJoCo tasks hold a raw ``mujoco.MjModel`` / ``mujoco.MjData``
pair, so the force and the perturbations are written the same way for both.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import mujoco
import numpy as np

from sb3_uacer.envs.core import AdversarialEnv, PhysicsParameter

# Prefix of an MjModel field -> (the element type its rows belong to, the count attribute, its word).
_ELEMENTS: dict[str, tuple[mujoco.mjtObj, str, str]] = {
    "body": (mujoco.mjtObj.mjOBJ_BODY, "nbody", "body"),
    "geom": (mujoco.mjtObj.mjOBJ_GEOM, "ngeom", "geom"),
    "jnt": (mujoco.mjtObj.mjOBJ_JOINT, "njnt", "joint"),
    "actuator": (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu", "actuator"),
    "site": (mujoco.mjtObj.mjOBJ_SITE, "nsite", "site"),
    "tendon": (mujoco.mjtObj.mjOBJ_TENDON, "ntendon", "tendon"),
}
# Physical lower bounds: (bound, whether the bound itself is allowed).
_LOWER_BOUNDS: dict[str, tuple[float, bool]] = {
    "body_mass": (0.0, False),
    "body_inertia": (0.0, False),
    "geom_friction": (0.0, True),
}
PARAMETER_HELP = (
    "'mass' or 'mass:<body>' (body_mass), 'friction' or 'friction:<geom>' (the tangential "
    "geom_friction[:, 0]), or '<MjModel field>[:<element>]' for a body_, geom_, jnt_, actuator_, site_ "
    "or tendon_ field"
)


FORCE_AXES = {"x": 0, "y": 1, "z": 2}
"""The world-frame axes a pushed body's force may have, by their column in ``xfrc_applied``."""
PLANAR_FORCE = ("x", "z")
"""The paper's tasks move in the x-z plane, and the adversary pushes in it (the QARL code's force)."""


def check_force_axes(task_name: str, force_axes: Sequence[str]) -> tuple[str, ...]:
    """``force_axes`` as a tuple of distinct names of ``FORCE_AXES``, else a ValueError naming it."""
    axes = tuple(force_axes) if not isinstance(force_axes, str) else ()
    if not axes or len(set(axes)) != len(axes) or not set(axes) <= FORCE_AXES.keys():
        raise ValueError(
            f"{task_name}: force_axes must be a non-empty sequence of distinct axes out of "
            f"{list(FORCE_AXES)}, got {force_axes!r}"
        )
    return axes


@contextmanager
def without_mujoco_warning(fragment: str) -> Iterator[None]:
    """Drop one known, harmless MuJoCo warning (cheetah's deprecated ``settotalmass``) while building a model.

    Without a handler MuJoCo prints its warnings and appends them to ``MUJOCO_LOG.TXT`` in the working
    folder, once per model built: thousands of appends to one shared file in a study. Other warnings go
    to the handler that was set (dm_control's logs them), else to Python's ``warnings``.
    """
    previous = mujoco.get_mju_user_warning()

    def handler(message: str) -> None:
        if fragment in message:
            return
        if previous is not None:
            previous(message)
        else:
            warnings.warn(f"MuJoCo: {message}", RuntimeWarning, stacklevel=2)

    mujoco.set_mju_user_warning(handler)
    try:
        yield
    finally:
        # A handler installed meanwhile (dm_control's, on its first import) is kept.
        if mujoco.get_mju_user_warning() == handler:
            mujoco.set_mju_user_warning(previous)


class MujocoAdversarialEnv(AdversarialEnv):
    """An :class:`AdversarialEnv` on a MuJoCo model: a world-frame force at each pushed body's centre of mass.

    With the default ``force_axes`` (x, z), adversary action ``a`` (after clipping and scaling) sets
    row ``i`` of ``xfrc_applied`` to ``[a[2i], 0, a[2i + 1], 0, 0, 0]`` for the i-th body of
    ``bodies`` (with other axes, one component per axis in their order), every other row to zero, and
    the force is held over all physics substeps of the control step. Physics parameters are named
    as in :data:`PARAMETER_HELP`; after an edit MuJoCo's derived constants are recomputed with
    ``mj_setConst``, so e.g. subtree masses (which velocity sensors and rewards use) follow a mass change,
    unless the edit is written under the reference protocol (``perturb(..., protocol="reference")``).
    """

    def _bind_bodies(self, bodies: Sequence[str], force_axes: tuple[str, ...] = PLANAR_FORCE) -> None:
        """Remember where the force components go; subclasses call this once ``model`` is live."""
        self._const_scratch: mujoco.MjData | None = None
        if isinstance(bodies, str) or len(bodies) == 0:
            raise ValueError(
                f"{self.task_name}: bodies must be a non-empty sequence of body names, got {bodies!r}"
            )
        self.bodies = tuple(bodies)
        self.force_axes = force_axes
        rows = [self._element_id("body", body) for body in self.bodies]
        # Flat xfrc_applied indices of the force's axes per body, in adversary-action order.
        self._force_index = [6 * row + FORCE_AXES[axis] for row in rows for axis in force_axes]

    # ``model`` and ``data`` are looked up in the task on every use, never cached: a copy of the env
    # (deepcopy, pickle; Gymnasium's MuJoCo tasks rebuild themselves then) must edit and push its
    # own simulation, not a detached copy of the original's arrays.
    @property
    def model(self) -> mujoco.MjModel:
        """The live MuJoCo model (what perturbations edit)."""
        raise NotImplementedError

    @property
    def data(self) -> mujoco.MjData:
        """The live MuJoCo simulation state."""
        raise NotImplementedError

    def _apply_adversary(self, force: list[float]) -> None:
        xfrc = self.data.xfrc_applied.reshape(-1)
        xfrc.fill(0.0)
        for index, value in zip(self._force_index, force, strict=True):
            xfrc[index] = value

    def _element_id(self, prefix: str, name: str) -> int:
        objtype, count, word = _ELEMENTS[prefix]
        element_id = mujoco.mj_name2id(self.model, objtype, name)
        if element_id < 0:
            names = [mujoco.mj_id2name(self.model, objtype, i) for i in range(getattr(self.model, count))]
            raise ValueError(
                f"{self.task_name}: unknown {word} {name!r}; the {word} names are {[n for n in names if n]}"
            )
        return element_id

    def physics_parameter(self, name: str) -> PhysicsParameter:
        """Resolve ``name`` (see :data:`PARAMETER_HELP`) to the live model values it denotes."""
        field, _, element = name.partition(":")
        column: Any = slice(None)
        if field == "mass":
            field = "body_mass"
        elif field == "friction":
            field, column = "geom_friction", 0
        prefix = field.split("_", 1)[0]
        array = getattr(self.model, field, None)
        if prefix not in _ELEMENTS or not isinstance(array, np.ndarray):
            raise ValueError(f"{self.task_name}: unknown physics parameter {name!r}; use {PARAMETER_HELP}")
        if element:
            rows: Any = self._element_id(prefix, element)
        else:
            rows = slice(1, None) if prefix == "body" else slice(None)  # body 0 is the static world
        index = (rows,) if array.ndim == 1 else (rows, column)
        lower, inclusive = _LOWER_BOUNDS.get(field, (-math.inf, True))
        return PhysicsParameter(name, array, index, lower, inclusive, self._recompute_constants)

    def _recompute_constants(self) -> None:
        """Update what MuJoCo derives from the model (subtree masses, inverse weights, ...) at ``qpos0``.

        ``mj_setConst`` writes scratch state into the ``MjData`` it gets, so it gets its own, never the
        running simulation's. On the nominal model it reproduces the compiled values bit for bit.
        """
        if self._const_scratch is None:
            self._const_scratch = mujoco.MjData(self.model)
        mujoco.mj_setConst(self.model, self._const_scratch)
