"""Which floating-point precision the networks compute in, and whether the hardware runs it natively.

``"bf16"`` multiplies the hidden layers in bfloat16 (8 bits of mantissa, fp32's range) with fp32
accumulation, keeping fp32 master weights, optimiser states and everything that is reduced or
compared: worth it only where the hardware multiplies bf16 natively (Intel AMX or AVX512-BF16, a
GPU with bf16 tensor cores). Elsewhere bf16 is emulated and slower than fp32, so it is refused.
"""

from __future__ import annotations

from typing import Any

import torch as th

PRECISIONS: dict[str, th.dtype] = {"fp32": th.float32, "bf16": th.bfloat16}
"""The precision names an algorithm takes, and the dtype its hidden-layer matmuls use."""


def bf16_unsupported_reason(device: th.device | str = "cpu") -> str | None:
    """Why ``device`` has no native bf16 matmuls, or ``None`` when it has them."""
    device = th.device(device)
    if device.type == "cpu":
        if th.cpu._is_amx_tile_supported() or th.cpu._is_avx512_bf16_supported():
            return None
        return (
            "this CPU has neither AMX (lscpu flag amx_bf16) nor AVX512-BF16 (avx512_bf16), so bf16 "
            "matmuls would be emulated and slower than fp32"
        )
    if device.type == "cuda":
        if not th.cuda.is_available():
            return "CUDA is not available"
        if th.cuda.is_bf16_supported(including_emulation=False):
            return None
        return (
            f"the GPU {th.cuda.get_device_name(device)} has no native bf16 (needs compute capability >= 8.0)"
        )
    return f"bf16 is supported here only on CPUs and CUDA GPUs, got device {device}"


def bf16_supported(device: th.device | str = "cpu") -> bool:
    """Whether ``device`` multiplies bf16 matrices natively (see ``bf16_unsupported_reason``)."""
    return bf16_unsupported_reason(device) is None


class PrecisionFallbackWarning(UserWarning):
    """A bf16 model loaded in fp32 where bf16 cannot run, for ``reason`` (a resumed run refuses it instead)."""

    def __init__(self, reason: str) -> None:
        super().__init__(
            f"the model was trained with precision='bf16', which this machine cannot run ({reason}): "
            "loaded with precision='fp32', the same weights (pass precision= to choose)"
        )
        self.reason = reason


def bf16_fallback_reason(saved_precision: Any, device: th.device | str) -> str | None:
    """Why a model saved with ``saved_precision`` cannot run it on ``device`` (a bf16 model where bf16
    cannot run, which then loads in fp32), or None."""
    return bf16_unsupported_reason(device) if saved_precision == "bf16" else None


def check_precision(precision: str) -> None:
    """Raise if ``precision`` is not one of ``PRECISIONS`` (no hardware check: see ``compute_dtype``)."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; allowed: {', '.join(PRECISIONS)}")


def compute_dtype(precision: str, device: th.device | str) -> th.dtype:
    """The dtype of ``precision`` on ``device``; raises if the name is unknown or the device lacks it."""
    check_precision(precision)
    if precision == "bf16":
        reason = bf16_unsupported_reason(device)
        if reason is not None:
            raise ValueError(f"precision='bf16' needs native bf16 matmuls: {reason}; use precision='fp32'")
    return PRECISIONS[precision]
