"""How an ensemble of K Q-values becomes one: TDU and the variants of the paper's ablations.

An aggregation maps member values ``q`` of shape ``(K, batch)`` and the training progress
``n / N`` in ``[0, 1]`` to one value per sample. UACERSAC uses the same object for the target
value V(s') (over the target critics) and for the actor loss (over the online critics).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import torch as th

from sb3_uacer.common.registry import resolve


def _finite_at_least(value: float, low: float, strict: bool = False) -> bool:
    """Whether ``value`` is a finite number >= ``low`` (> ``low`` when ``strict``); False for NaN."""
    return math.isfinite(value) and (value > low if strict else value >= low)


def _check_progress(progress: float) -> None:
    if not 0.0 <= progress <= 1.0:
        raise ValueError(f"training progress must lie in [0, 1], got {progress}")


class BetaSchedule(ABC):
    """The uncertainty coefficient beta as a function of the training progress n / N."""

    @abstractmethod
    def __call__(self, progress: float) -> float: ...


@dataclass(frozen=True)
class ExponentialDecay(BetaSchedule):
    """TDU's schedule ``beta(n) = beta0 * exp(-decay * n / N) + beta_min`` with ``beta0 + beta_min = 1``."""

    beta0: float = 0.85
    beta_min: float = 0.15
    decay: float = 3.0

    def __post_init__(self) -> None:
        if not (_finite_at_least(self.beta0, 0) and _finite_at_least(self.beta_min, 0)):
            raise ValueError(
                f"beta0 and beta_min must be finite and >= 0, got beta0={self.beta0}, beta_min={self.beta_min}"
            )
        if not math.isclose(self.beta0 + self.beta_min, 1.0, abs_tol=1e-9):
            raise ValueError(
                f"TDU requires beta0 + beta_min = 1 (so that beta(0) = 1), got beta0={self.beta0} + "
                f"beta_min={self.beta_min} = {self.beta0 + self.beta_min}; use aggregation='constant' or "
                "'linear' for other schedules"
            )
        if not _finite_at_least(self.decay, 0, strict=True):
            raise ValueError(f"the decay speed lambda must be finite and > 0, got decay={self.decay}")

    def __call__(self, progress: float) -> float:
        _check_progress(progress)
        return self.beta0 * math.exp(-self.decay * progress) + self.beta_min


@dataclass(frozen=True)
class ConstantBeta(BetaSchedule):
    """A fixed coefficient: 0 is the plain ensemble mean, 1 the constant optimistic weighting."""

    beta: float = 1.0

    def __post_init__(self) -> None:
        if not _finite_at_least(self.beta, 0):
            raise ValueError(f"beta must be finite and >= 0, got beta={self.beta}")

    def __call__(self, progress: float) -> float:
        _check_progress(progress)
        return self.beta


@dataclass(frozen=True)
class LinearBeta(BetaSchedule):
    """Beta moving linearly from ``start`` (n = 0) to ``end`` (n = N)."""

    start: float = 1.0
    end: float = 0.0

    def __post_init__(self) -> None:
        if not (_finite_at_least(self.start, 0) and _finite_at_least(self.end, 0)):
            raise ValueError(f"start and end must be finite and >= 0, got start={self.start}, end={self.end}")

    def __call__(self, progress: float) -> float:
        _check_progress(progress)
        return self.start + (self.end - self.start) * progress


class QAggregation(ABC):
    """Reduces member Q-values ``(K, batch)`` to ``(batch,)``."""

    @abstractmethod
    def __call__(self, q_values: th.Tensor, progress: float) -> th.Tensor: ...

    def beta(self, progress: float) -> float:
        """The uncertainty coefficient in use at ``progress`` (NaN where the rule has none)."""
        return math.nan


@dataclass(frozen=True)
class MeanStd(QAggregation):
    """``mean + sign * beta(n) * std`` over the members, std with the 1 / (K - 1) (Bessel) variance.

    ``sign = +1`` is the optimistic TDU family; ``sign = -1`` the pessimistic variants.
    """

    schedule: BetaSchedule
    sign: int = 1

    def __post_init__(self) -> None:
        if self.sign not in (1, -1):
            raise ValueError(f"sign must be +1 or -1, got {self.sign}")

    def beta(self, progress: float) -> float:
        return self.schedule(progress)

    def __call__(self, q_values: th.Tensor, progress: float) -> th.Tensor:
        std, mean = th.std_mean(q_values, dim=0, correction=1)
        return mean + (self.sign * self.schedule(progress)) * std


@dataclass(frozen=True)
class Min(QAggregation):
    """The minimum over the members: SAC's clipped double-Q with K = 2, "pessimism-min" for K > 2."""

    def __call__(self, q_values: th.Tensor, progress: float) -> th.Tensor:
        _check_progress(progress)
        return q_values.min(dim=0).values


def _tdu(**kwargs: Any) -> QAggregation:
    return MeanStd(ExponentialDecay(**kwargs))


AGGREGATIONS: dict[str, Any] = {
    "tdu": _tdu,
    "mean": lambda: MeanStd(ConstantBeta(0.0)),
    "constant": lambda beta=1.0: MeanStd(ConstantBeta(beta)),
    "linear": lambda start=1.0, end=0.0: MeanStd(LinearBeta(start, end)),
    "min": Min,
    "pessimism-min": Min,
    "pessimism-dec": lambda start=1.0, end=0.0: MeanStd(LinearBeta(start, end), sign=-1),
    "pessimism-inc": lambda start=0.0, end=1.0: MeanStd(LinearBeta(start, end), sign=-1),
}
"""Names of the paper's aggregations, each a factory of keyword arguments (see the classes above)."""


def make_aggregation(aggregation: str | QAggregation, **kwargs: Any) -> QAggregation:
    """Resolve an aggregation name (with its keyword arguments) or pass an instance through."""
    return resolve(aggregation, QAggregation, AGGREGATIONS, "aggregation", "Min()", **kwargs)
