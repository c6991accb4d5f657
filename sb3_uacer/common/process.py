"""The command line's process-wide settings for speed; importing the library makes none of them.

- glibc's malloc keeps freed memory (:func:`~sb3_uacer.common.allocator.keep_freed_memory`);
- torch's distribution argument checks are off: SB3 builds a ``Normal`` in every ``predict`` and
  gradient step, and checking its arguments took ~90 of ~440 us of a batch-1 ``predict`` of a paper-size
  actor (``benchmarks/predict_cost.py``: 2-core AMD EPYC, family 25 model 1, 1 thread, 2026-12-24),
  two per env step of an adversarial phase. The sampled actions are the same bit for bit; a diverged
  actor's NaN actions are still refused, by the env they are sent to.
"""

from __future__ import annotations

import torch

from sb3_uacer.common.allocator import keep_freed_memory


def tune_process() -> None:
    """Make both settings (a bad ``SB3_UACER_MALLOC`` is a ValueError, before either)."""
    keep_freed_memory()
    torch.distributions.Distribution.set_default_validate_args(False)
