"""Shared helpers of the environment tests."""

from collections.abc import Callable

import mujoco
import numpy as np
import pytest


@pytest.fixture
def model_snapshot() -> Callable[[mujoco.MjModel], dict[str, bytes]]:
    """Every array of an MjModel (and its statistics) as raw bytes, for bit-for-bit comparisons."""

    def snapshot(model: mujoco.MjModel) -> dict[str, bytes]:
        arrays = {}
        for name in dir(model):
            value = getattr(model, name, None) if not name.startswith("_") else None
            if isinstance(value, np.ndarray):
                arrays[name] = value.tobytes()
        stat = model.stat
        arrays["stat"] = np.array([stat.meaninertia, stat.meanmass, stat.meansize, stat.extent]).tobytes()
        return arrays

    return snapshot


@pytest.fixture
def random_actions() -> Callable[..., list[np.ndarray]]:
    """``count`` reproducible uniform actions of a Box space."""

    def draw(space, count: int, seed: int = 0) -> list[np.ndarray]:
        rng = np.random.default_rng(seed)
        return [rng.uniform(space.low, space.high).astype(space.dtype) for _ in range(count)]

    return draw
