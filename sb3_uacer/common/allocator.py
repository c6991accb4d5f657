"""glibc's malloc set to keep an ensemble step's large temporaries in the process from step to step.

The tensors of a K-member ensemble are K times those of one critic (K = 5, 3 x 256, batch 256:
1.3 MB each). glibc gives such blocks back to the OS when a step frees them and the next step
page-faults them in again: 187-1,207 page faults per UACERSAC gradient step at K = 5 with
diversity (419-936 without; 2-core AMD EPYC, family 25 model 1, 2026-12-17), none for SB3's SAC,
whose per-critic tensors are 256 KB. Keeping up to 64 MiB of freed memory removes them (K = 5 with
diversity about 5% faster per gradient step on one thread of that CPU, ``benchmarks/throughput.md``). It is a process-wide
setting, so the library never makes it on import: the command line (``python -m sb3_uacer``,
``python -m sb3_uacer.zoo``) and each run of a sweep call :func:`keep_freed_memory`, and a script
may too.
"""

from __future__ import annotations

import ctypes
import os
import platform

MMAP_THRESHOLD = 32 * 2**20
"""Blocks below this come from the heap, not from their own ``mmap`` (glibc's own dynamic limit)."""
TRIM_THRESHOLD = 64 * 2**20
"""Freed heap memory kept before glibc returns any of it to the OS."""
TOP_PAD = 64 * 2**20
"""Address space the heap grows by at once (pages are only touched when used), so that it grows rarely."""
OPT_OUT = "SB3_UACER_MALLOC"
"""``SB3_UACER_MALLOC=default`` keeps glibc's defaults (``keep``, the same as unset, sets them)."""
USER_SETTINGS = (
    "MALLOC_MMAP_THRESHOLD_",
    "MALLOC_TRIM_THRESHOLD_",
    "MALLOC_TOP_PAD_",
    "MALLOC_MMAP_MAX_",
    "GLIBC_TUNABLES",
)
"""Environment variables by which a user sets glibc's malloc; any of them leaves it alone."""
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3  # glibc's malloc.h


def _mallopt(parameter: int, value: int) -> bool:
    return bool(ctypes.CDLL(None).mallopt(parameter, value))


def keep_freed_memory() -> bool:
    """Set glibc's ``mallopt`` (``MMAP_THRESHOLD``, ``TRIM_THRESHOLD``, ``TOP_PAD``); True if they were set.

    Nothing is changed on another C library, when ``SB3_UACER_MALLOC=default``, or when the
    environment already sets glibc's malloc (``USER_SETTINGS``: setting one threshold alone switches
    off glibc's dynamic ``mmap`` threshold, and the user's choice stands).
    """
    choice = os.environ.get(OPT_OUT, "keep")
    if choice not in ("keep", "default"):
        raise ValueError(f"{OPT_OUT} must be 'keep' or 'default', got {choice!r}")
    if choice == "default" or any(name in os.environ for name in USER_SETTINGS):
        return False
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    settings = (
        (_M_MMAP_THRESHOLD, MMAP_THRESHOLD),
        (_M_TRIM_THRESHOLD, TRIM_THRESHOLD),
        (_M_TOP_PAD, TOP_PAD),
    )
    return all([_mallopt(parameter, value) for parameter, value in settings])
