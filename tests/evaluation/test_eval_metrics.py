"""The training-stability metric and the across-seed statistics, against hand computations."""

import math

import numpy as np
import pytest
from scipy import stats

from sb3_uacer.evaluation import confidence_band, mean_se, stability_over_seeds, training_stability


@pytest.mark.parametrize(
    ("robustness", "decreases", "all_pairs"),
    [
        ([100.0, 80.0, 90.0, 45.0], (20.0 + 50.0) / 2, (20.0 + 0.0 + 50.0) / 3),
        ([-100.0, -150.0, -120.0], 50.0, (50.0 + 0.0) / 2),  # negative returns: relative to |R_i|
        ([0.0, 0.0, 5.0, 0.0], 100.0, (0.0 + 0.0 + 100.0) / 3),  # R_i = 0 without a decrease: none
        ([1.0, 2.0, 3.0, 10.0], 0.0, 0.0),  # monotone increasing: no decrease to average
        ([7.0, 7.0], 0.0, 0.0),
        ([50.0, -50.0], 200.0, 200.0),
    ],
)
def test_training_stability_matches_hand_computation(robustness, decreases, all_pairs):
    assert training_stability(robustness) == pytest.approx(decreases, rel=1e-12)
    assert training_stability(robustness, pairs="decreases") == pytest.approx(decreases, rel=1e-12)
    assert training_stability(robustness, pairs="all") == pytest.approx(all_pairs, rel=1e-12)


def test_the_default_reaches_the_papers_sparse_cartpole_numbers():
    """A return flickering between 0 and small values (the paper's MixedNE-LD there: 88.3%)."""
    flicker = [5.0, 0.0, 2.0, 0.0, 3.0, 0.3, 1.0, 0.0]
    assert training_stability(flicker) == pytest.approx((100.0 + 100.0 + 90.0 + 100.0) / 4)
    assert training_stability(flicker, pairs="all") == pytest.approx(390.0 / 7)


def test_training_stability_names_an_unknown_pairs_choice():
    with pytest.raises(ValueError, match=r"pairs must be one of 'decreases', 'all', got 'some'"):
        training_stability([1.0, 0.5], pairs="some")


def test_a_fall_from_zero_is_an_infinite_decrease():
    assert training_stability([0.0, -1.0, -1.0]) == math.inf


@pytest.mark.parametrize(
    ("robustness", "message"),
    [
        ([], r"^training stability needs a 1-D sequence of at least two evaluations, got array\(\[\]"),
        (
            [3.0],
            r"^training stability needs a 1-D sequence of at least two evaluations, got array\(\[3\.\]\)$",
        ),
        (
            [[1.0, 2.0]],
            r"^training stability needs a 1-D sequence of at least two evaluations, got array\(\[\[1",
        ),
        ([1.0, math.nan], r"^robustness numbers must be finite, got array\(\[ 1., nan\]\)$"),
        ([1.0, math.inf], r"^robustness numbers must be finite, got array\(\[ 1., inf\]\)$"),
    ],
)
def test_training_stability_refuses_too_short_or_non_finite_input(robustness, message):
    with pytest.raises(ValueError, match=message):
        training_stability(robustness)


def test_mean_se_ignores_missing_values():
    assert mean_se([1.0, 2.0, 3.0, 4.0]) == pytest.approx((2.5, math.sqrt(5.0 / 3.0) / 2.0, 4))
    assert mean_se([1.0, math.nan, 3.0]) == pytest.approx((2.0, 1.0, 2))
    single = mean_se([4.0])
    assert (single.mean, single.n) == (4.0, 1) and math.isnan(single.sem)
    with pytest.raises(ValueError, match="at least one"):
        mean_se([math.nan])


def test_stability_over_seeds_is_mean_and_standard_error_of_the_per_seed_metric():
    # seed 1: 20%; seed 2: (50% + 50%) / 2 = 50%
    summary = stability_over_seeds([[100.0, 80.0], [100.0, 50.0, 25.0]])
    assert summary == pytest.approx((35.0, 15.0, 2))
    # seed 1: 20%; seed 2: the one decrease, 50% (the increase is not averaged in)
    assert stability_over_seeds([[100.0, 80.0], [100.0, 50.0, 60.0]]) == pytest.approx((35.0, 15.0, 2))


def _t_quantile_df2(p: float) -> float:
    """Student-t quantile with 2 degrees of freedom in closed form."""
    return (2 * p - 1) * math.sqrt(2 / (4 * p * (1 - p)))


@pytest.mark.parametrize("confidence", [0.95, 0.5])
@pytest.mark.parametrize("ddof", [0, 1])
def test_confidence_band_matches_hand_computation(confidence, ddof):
    curves = [[1.0, 2.0, math.nan], [3.0, 6.0, math.nan], [5.0, 4.0, 7.0]]
    band = confidence_band(curves, confidence, ddof=ddof)
    np.testing.assert_array_equal(band.n, [3, 3, 1])
    np.testing.assert_allclose(band.mean, [3.0, 4.0, 7.0])
    # both full columns: sum of squared deviations 8, so std sqrt(8 / 3) (ddof 0) or 2 (ddof 1)
    sem = math.sqrt(8.0 / (3 - ddof)) / math.sqrt(3.0)
    np.testing.assert_allclose(band.sem[:2], [sem, sem])
    half = _t_quantile_df2(0.5 + confidence / 2) * sem
    np.testing.assert_allclose(band.lower[:2], [3.0 - half, 4.0 - half])
    np.testing.assert_allclose(band.upper[:2], [3.0 + half, 4.0 + half])
    assert np.isnan([band.sem[2], band.lower[2], band.upper[2]]).all()  # one seed: no interval


def test_the_default_band_is_the_reference_codes():
    """plot_results.py: mean +- |t.ppf(0.025, n - 1)| * np.std(values) / sqrt(n), numpy's ddof 0."""
    seeds = np.array([[1.0, 10.0], [2.0, 12.0], [4.0, 11.0], [8.0, 20.0], [9.0, 15.0]])
    t_crit = abs(stats.t.ppf(0.025, 4))
    half = t_crit * np.std(seeds, axis=0) / math.sqrt(5)
    band = confidence_band(seeds)
    np.testing.assert_allclose(band.lower, seeds.mean(axis=0) - half, rtol=1e-12)
    np.testing.assert_allclose(band.upper, seeds.mean(axis=0) + half, rtol=1e-12)


def test_confidence_band_refuses_bad_input():
    with pytest.raises(ValueError, match=r"^curves must not contain inf \(NaN marks a missing value\)$"):
        confidence_band([[1.0, math.inf]])
    with pytest.raises(ValueError, match=r"^confidence must be in \(0, 1\), got 1.0$"):
        confidence_band([[1.0]], confidence=1.0)
    with pytest.raises(ValueError, match=r"^curves must be 2-D \(seeds x points\), got shape \(2, 2, 2\)$"):
        confidence_band(np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match=r"ddof must be 0 .* or 1 .*, got 2"):
        confidence_band([[1.0]], ddof=2)
