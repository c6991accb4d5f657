"""The training-stability metric (paper Table III) and the across-seed statistics of the tables and figures.

Tables report mean +- standard error over seeds; curves show the mean with a Student-t 95% confidence
band, the paper's shaded regions, built as the reference code's plotting builds it. Missing values (a
seed that stopped early, a seed without a file) are NaN and are left out of every statistic.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

from sb3_uacer.common.registry import check_choice

STABILITY_PAIRS = ("decreases", "all")
"""Which consecutive pairs :func:`training_stability` averages over."""


def training_stability(robustness: ArrayLike, pairs: str = "decreases") -> float:
    """Mean percentage decrease of the robustness number between consecutive evaluations.

    The decrease of a pair is ``(R_i - R_{i+1}) / |R_i| * 100``. The paper: "computing the percentage
    decrease ... between consecutive (i.e., i and i+1) robustness evaluations and averaging these
    decreases over the entire training process". ``pairs="decreases"`` (default) averages over the
    pairs that decreased, 0 when none did: the paper's Table III needs it (its SAC MixedNE-LD on the
    sparse cartpole, 88.3%, is out of reach of the mean over all pairs, at most 81% with that task's
    returns). ``pairs="all"`` averages over all n - 1 pairs, increases counting 0. Lower is more
    stable.

    A pair with ``R_i = 0`` decreases by ``inf`` when ``R_{i+1} < 0`` (a fall from zero is unbounded
    relative to zero), which makes the metric ``inf``; from 0 to ``R_{i+1} >= 0`` is no decrease.

    :param robustness: the robustness numbers in evaluation order.
    :param pairs: ``"decreases"`` or ``"all"`` (above).
    :raises ValueError: with fewer than two values (no pair), a value that is not finite, or another
        ``pairs``.
    """
    check_choice("pairs", pairs, STABILITY_PAIRS)
    values = np.asarray(robustness, dtype=np.float64)
    if values.ndim != 1 or values.size < 2:
        raise ValueError(
            f"training stability needs a 1-D sequence of at least two evaluations, got {values!r}"
        )
    if not np.isfinite(values).all():
        raise ValueError(f"robustness numbers must be finite, got {values!r}")
    before, after = values[:-1], values[1:]
    decrease = np.maximum(before - after, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        relative = np.where(decrease > 0.0, decrease / np.abs(before), 0.0)
    if pairs == "decreases":
        relative = relative[decrease > 0.0]
        if relative.size == 0:
            return 0.0
    return float(relative.mean() * 100.0)


class MeanSE(NamedTuple):
    """A mean over seeds, its standard error (NaN with fewer than two seeds) and the number of seeds."""

    mean: float
    sem: float
    n: int


def mean_se(values: ArrayLike) -> MeanSE:
    """Mean and standard error (``std(ddof=1) / sqrt(n)``) of the non-NaN ``values``.

    :raises ValueError: when no value is present.
    """
    present = np.asarray(values, dtype=np.float64).ravel()
    present = present[~np.isnan(present)]
    if present.size == 0:
        raise ValueError("mean_se needs at least one value that is not NaN")
    with np.errstate(invalid="ignore"):  # an inf value: the mean is inf and the standard error NaN
        sem = float(stats.sem(present)) if present.size > 1 else float("nan")
    return MeanSE(float(present.mean()), sem, int(present.size))


def stability_over_seeds(robustness_curves: Iterable[ArrayLike]) -> MeanSE:
    """:func:`training_stability` of each seed's robustness numbers, as mean +- standard error over seeds."""
    return mean_se([training_stability(curve) for curve in robustness_curves])


@dataclass(frozen=True)
class ConfidenceBand:
    """Per-point statistics of curves across seeds; bounds are NaN where fewer than two seeds have a value.

    ``sem`` is the ``std / sqrt(n)`` the bounds are built from (with the band's ``ddof``).
    """

    mean: np.ndarray
    sem: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    n: np.ndarray


def confidence_band(curves: ArrayLike, confidence: float = 0.95, ddof: int = 0) -> ConfidenceBand:
    """Mean and Student-t ``confidence`` interval per point of ``curves`` (seeds x points).

    ``mean +- t_{(1 + confidence) / 2, n - 1} std / sqrt(n)``. With ``ddof=0`` (default) ``std`` is
    numpy's default, the population std, as in the reference code's ``plot_results.py``
    (``calculate_95_confidence_interval``), from which the paper's shaded regions most likely come;
    ``ddof=1`` (the sample std) gives the textbook interval, wider by ``sqrt(n / (n - 1))``: 1.118 at
    the paper's five seeds. NaN marks a seed without a value at that point; each point uses the seeds
    that have one.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if ddof not in (0, 1):
        raise ValueError(f"ddof must be 0 (the reference's band) or 1 (the textbook's), got {ddof!r}")
    array = np.atleast_2d(np.asarray(curves, dtype=np.float64))
    if array.ndim != 2:
        raise ValueError(f"curves must be 2-D (seeds x points), got shape {array.shape}")
    if np.isinf(array).any():
        raise ValueError("curves must not contain inf (NaN marks a missing value)")
    masked = np.ma.masked_invalid(array)
    n = masked.count(axis=0)
    mean = masked.mean(axis=0).filled(np.nan)
    sem = (masked.std(axis=0, ddof=ddof) / np.sqrt(np.maximum(n, 1))).filled(np.nan)
    sem[n < 2] = np.nan  # one seed: no spread, no band
    half_width = stats.t.ppf(0.5 + confidence / 2.0, df=n - 1) * sem
    return ConfidenceBand(mean, sem, mean - half_width, mean + half_width, n)
