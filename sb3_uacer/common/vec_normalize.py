"""The observations a model acts on when it learned under SB3's ``VecNormalize``.

A model trained inside ``VecNormalize`` acts on normalised observations. The package's single-env
loops (the robustness sweeps, the worst case, a frozen opponent inside a view) step plain Gymnasium
envs, so they normalise with the model's own ``VecNormalize`` statistics (read, never updated) before
``predict``, as SB3's ``EvalCallback`` does with a synced evaluation ``VecNormalize``.
"""

from __future__ import annotations

from typing import Any


def normalized_observation(model: object, observation: Any) -> Any:
    """``observation`` as ``model`` takes it: normalised by its ``VecNormalize``, if it has one."""
    get_vec_normalize_env = getattr(
        model, "get_vec_normalize_env", None
    )  # SB3 algorithms; policies have none
    vec_normalize = get_vec_normalize_env() if get_vec_normalize_env is not None else None
    if vec_normalize is None:
        return observation
    return vec_normalize.normalize_obs(observation)
