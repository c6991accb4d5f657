"""Adversary-enabled environments: the shared two-player env, its single-agent views, perturbations.

Importing this package registers the Gymnasium ids (string entry points: no simulator is imported
until an env is made) and, on a headless Linux machine, picks MuJoCo's OpenGL backend.
"""

from sb3_uacer.envs._rendering import select_headless_gl
from sb3_uacer.envs.core import AdversarialEnv, PhysicsParameter
from sb3_uacer.envs.perturbation import PROTOCOLS, ROBUSTNESS_GRIDS, RobustnessGrid, perturb, robustness_grid
from sb3_uacer.envs.registration import TASKS, make_shared_env, register_envs, shared_env_id, view_id
from sb3_uacer.envs.views import AdversaryView, OpponentView, ProtagonistView, shared_env_of

select_headless_gl()
register_envs()

__all__ = [
    "PROTOCOLS",
    "ROBUSTNESS_GRIDS",
    "TASKS",
    "AdversarialEnv",
    "AdversaryView",
    "OpponentView",
    "PhysicsParameter",
    "ProtagonistView",
    "RobustnessGrid",
    "make_shared_env",
    "perturb",
    "register_envs",
    "robustness_grid",
    "shared_env_id",
    "shared_env_of",
    "view_id",
]
