"""Evaluations that neither depend on nor move the caller's random streams.

An evaluation given a seed must give the same number whatever the caller drew before it, and leave the
caller's streams where they were (a training run that evaluates mid-way must not change its own course).
"""

from __future__ import annotations

import contextlib
import random
from collections.abc import Iterator

import numpy as np
import torch


def forked_torch_rng(device: torch.device) -> contextlib.AbstractContextManager[None]:
    """Fork torch's RNG (CPU and ``device``'s): draws inside neither read nor move the streams outside."""
    if device.type == "cpu":
        return torch.random.fork_rng(devices=[])
    module = torch.get_device_module(device.type)
    index = device.index if device.index is not None else module.current_device()
    return torch.random.fork_rng(devices=[index], device_type=device.type)


@contextlib.contextmanager
def seeded_global_rngs(seed: int | None, device: torch.device) -> Iterator[None]:
    """Python's, numpy's and torch's global RNGs seeded with ``seed`` inside (as SB3's
    ``set_random_seed``), and restored afterwards; ``seed=None`` leaves them as they are, unforked."""
    if seed is None:
        yield
        return
    python_state, numpy_state = random.getstate(), np.random.get_state()
    try:
        with forked_torch_rng(device):
            random.seed(seed)
            np.random.seed(seed)
            torch.manual_seed(seed)
            yield
    finally:
        random.setstate(python_state)
        np.random.set_state(numpy_state)
