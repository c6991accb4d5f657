"""Every aggregation against a numpy hand computation, and the schedules' constraints."""

import math

import numpy as np
import pytest
import torch as th

from sb3_uacer.common.aggregation import (
    AGGREGATIONS,
    ConstantBeta,
    ExponentialDecay,
    LinearBeta,
    MeanStd,
    make_aggregation,
)

Q = np.array([[1.0, -2.0, 0.5], [3.0, 0.0, 0.5], [2.0, 4.0, 0.5], [0.0, 1.0, 0.5], [-1.0, 2.0, 0.5]])
"""Five members (rows) of three samples (columns); the last sample has zero spread."""


def ddof1_std(q: np.ndarray) -> np.ndarray:
    return np.sqrt(((q - q.mean(axis=0)) ** 2).sum(axis=0) / (q.shape[0] - 1))


def tdu_beta(progress: float) -> float:
    return 0.85 * math.exp(-3.0 * progress) + 0.15


EXPECTED = {
    "tdu": lambda q, p: q.mean(0) + tdu_beta(p) * ddof1_std(q),
    "mean": lambda q, p: q.mean(0),
    "constant": lambda q, p: q.mean(0) + 1.0 * ddof1_std(q),
    "linear": lambda q, p: q.mean(0) + (1.0 - p) * ddof1_std(q),
    "min": lambda q, p: q.min(0),
    "pessimism-min": lambda q, p: q.min(0),
    "pessimism-dec": lambda q, p: q.mean(0) - (1.0 - p) * ddof1_std(q),
    "pessimism-inc": lambda q, p: q.mean(0) - p * ddof1_std(q),
}


def test_every_named_aggregation_has_a_hand_computation() -> None:
    assert set(EXPECTED) == set(AGGREGATIONS)


@pytest.mark.parametrize("name", sorted(EXPECTED))
@pytest.mark.parametrize("progress", [0.0, 0.3, 1.0])
def test_aggregation_matches_numpy(name: str, progress: float) -> None:
    result = make_aggregation(name)(th.tensor(Q, dtype=th.float64), progress)
    np.testing.assert_allclose(result.numpy(), EXPECTED[name](Q, progress), rtol=1e-12, atol=1e-12)


def test_std_is_unbiased() -> None:
    q = th.tensor([[0.0], [2.0]], dtype=th.float64)  # mean 1, ddof=1 std sqrt(2), ddof=0 std 1
    result = make_aggregation("constant", beta=1.0)(q, 0.0)
    assert result.item() == pytest.approx(1.0 + math.sqrt(2.0))


def test_tdu_schedule_values() -> None:
    schedule = ExponentialDecay()
    assert schedule(0.0) == pytest.approx(1.0)
    assert schedule(1.0) == pytest.approx(0.85 * math.exp(-3.0) + 0.15)
    assert schedule(1.0) == pytest.approx(0.1923, abs=5e-5)
    assert schedule(0.5) == pytest.approx(0.85 * math.exp(-1.5) + 0.15)
    assert make_aggregation("tdu", beta0=0.9, beta_min=0.1, decay=5.0).beta(1.0) == pytest.approx(
        0.9 * math.exp(-5.0) + 0.1
    )


def test_other_schedules() -> None:
    assert LinearBeta()(0.25) == pytest.approx(0.75)
    assert LinearBeta(0.0, 1.0)(0.25) == pytest.approx(0.25)
    assert ConstantBeta(0.4)(0.9) == 0.4
    assert math.isnan(make_aggregation("min").beta(0.5))


def test_instance_passes_through() -> None:
    aggregation = MeanStd(ConstantBeta(0.5), sign=-1)
    assert make_aggregation(aggregation) is aggregation


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(beta0=0.9, beta_min=0.15), r"beta0 \+ beta_min = 1.*beta0=0.9.*1.05"),
        (dict(beta0=1.2, beta_min=-0.2), r"must be finite and >= 0, got beta0=1.2, beta_min=-0.2"),
        (dict(beta0=math.nan, beta_min=0.15), r"must be finite and >= 0, got beta0=nan, beta_min=0.15"),
        (dict(decay=0.0), r"lambda must be finite and > 0, got decay=0.0"),
        (dict(decay=-1.0), r"lambda must be finite and > 0, got decay=-1.0"),
        (dict(decay=math.inf), r"lambda must be finite and > 0, got decay=inf"),
    ],
)
def test_bad_tdu_parameters(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        make_aggregation("tdu", **kwargs)


def test_unknown_aggregation_names_the_allowed_ones() -> None:
    with pytest.raises(
        ValueError, match=r"unknown aggregation 'median'; allowed: constant, linear, mean, min"
    ):
        make_aggregation("median")


def test_bad_aggregation_kwargs() -> None:
    with pytest.raises(ValueError, match=r"bad aggregation_kwargs \{'bta': 1\} for aggregation 'constant'"):
        make_aggregation("constant", bta=1)
    with pytest.raises(ValueError, match="beta must be finite and >= 0, got beta=-1"):
        make_aggregation("constant", beta=-1)
    with pytest.raises(ValueError, match="beta must be finite and >= 0, got beta=nan"):
        make_aggregation("constant", beta=math.nan)
    with pytest.raises(ValueError, match=r"start and end must be finite and >= 0, got start=1\.0, end=inf"):
        make_aggregation("linear", end=math.inf)


def test_progress_outside_unit_interval() -> None:
    with pytest.raises(ValueError, match=r"training progress must lie in \[0, 1\], got 1.5"):
        make_aggregation("tdu")(th.zeros(2, 1), 1.5)
