"""QARLTemperatureTeacher: closed-form KL, the constrained update's guarantees, state, errors."""

import itertools
import json
import math
import pickle
import warnings

import numpy as np
import pytest
import torch
from scipy import integrate, optimize, stats

from sb3_uacer.adversarial import qarl_teacher
from sb3_uacer.adversarial.qarl_teacher import (
    PERFORMANCE_LOWER_BOUNDS,
    QARLTemperatureTeacher,
    TeacherUpdate,
    gamma_kl,
)

torch.set_num_threads(1)

RATE = 1000.0


def _hand_weighted_return(k: float, k_old: float, alphas: np.ndarray, returns: np.ndarray) -> float:
    """mean_n p_k(alpha_n) / p_k_old(alpha_n) * G_n, straight from scipy's Gamma densities."""
    ratio = np.exp(
        stats.gamma.logpdf(alphas, k, scale=1 / RATE) - stats.gamma.logpdf(alphas, k_old, scale=1 / RATE)
    )
    return float(np.mean(ratio * returns))


def _feed(teacher: QARLTemperatureTeacher, alphas: np.ndarray, returns: np.ndarray) -> TeacherUpdate:
    """Record a full batch; only its last record may (and must) trigger the update attempt."""
    outcomes = [teacher.record(a, g) for a, g in zip(alphas, returns, strict=True)]
    assert all(o is None for o in outcomes[:-1])
    assert outcomes[-1] is not None
    return outcomes[-1]


def test_kl_literal_value() -> None:
    # KL(Gamma(2) || Gamma(1)) = (2 - 1) psi(2) - ln 1! + ln 0! = psi(2) = 1 - Euler's gamma.
    assert gamma_kl(2.0, 1.0) == pytest.approx(1.0 - 0.5772156649015329, rel=1e-14)
    assert gamma_kl(7.3, 7.3) == 0.0


@pytest.mark.parametrize(
    ("a", "b", "rate"), [(50.0, 1.0, 1000.0), (43.3, 50.0, 1000.0), (2.5, 7.0, 1.0), (1.0, 3.0, 20.0)]
)
def test_closed_form_kl_matches_numerical_integration(a: float, b: float, rate: float) -> None:
    p, q = stats.gamma(a, scale=1 / rate), stats.gamma(b, scale=1 / rate)

    def integrand(x: float) -> float:
        return p.pdf(x) * (p.logpdf(x) - q.logpdf(x))

    lo, hi = p.ppf(1e-13), p.ppf(1 - 1e-13)
    numerical, _ = integrate.quad(integrand, lo, hi, limit=500, epsabs=1e-13, epsrel=1e-11)
    assert gamma_kl(a, b) == pytest.approx(numerical, rel=1e-7)


def test_sample_is_gamma_with_fixed_rate() -> None:
    teacher = QARLTemperatureTeacher(10.0)
    draws = teacher.sample(5, np.random.default_rng(3))
    expected = np.random.default_rng(3).gamma(shape=50.0, scale=1e-3, size=5)
    np.testing.assert_array_equal(draws, expected)
    assert teacher.mean_temperature == 0.05
    many = teacher.sample(20000, np.random.default_rng(4))
    assert many.mean() == pytest.approx(0.05, rel=0.01)
    assert teacher.sample(0, np.random.default_rng(0)).shape == (0,)


def test_below_bound_keeps_k_and_clears_records() -> None:
    teacher = QARLTemperatureTeacher(10.0)
    alphas = teacher.sample(30, np.random.default_rng(0))
    returns = np.full(30, 9.0)
    returns[0] = 38.7  # mean 9.99 < 10
    outcome = _feed(teacher, alphas, returns)
    assert outcome.status == "below_bound"
    assert teacher.concentration == 50.0
    assert outcome.mean_return == pytest.approx(9.99)
    assert (teacher.num_pending, teacher.num_update_attempts, teacher.num_updates) == (0, 1, 0)


def test_mean_exactly_at_bound_attempts_the_update() -> None:
    teacher = QARLTemperatureTeacher(10.0)
    outcome = _feed(teacher, teacher.sample(30, np.random.default_rng(1)), np.full(30, 10.0))
    assert (outcome.status, outcome.mean_return) == ("updated", 10.0)  # the optimiser ran (its answer kept)


def test_high_returns_step_just_inside_the_trust_region_then_reach_the_target() -> None:
    # With returns far above the bound only the KL constraint binds. trust-constr's interior-point
    # iterates stop just inside the trust region, at 43.314 (as the QARL reference code's optimiser
    # does), not on its boundary, the root of KL(Gamma(k) || Gamma(50)) = 0.5 below 50.
    boundary = optimize.brentq(lambda k: gamma_kl(k, 50.0) - 0.5, 1.0, 50.0, xtol=1e-12)
    assert boundary == pytest.approx(43.29355, abs=1e-5)
    teacher = QARLTemperatureTeacher(10.0)
    rng = np.random.default_rng(0)
    outcome = _feed(teacher, teacher.sample(30, rng), np.full(30, 1e4))
    assert outcome.status == "updated"
    assert teacher.concentration == pytest.approx(43.3138, abs=2e-3)
    assert teacher.concentration > boundary + 0.01
    assert 0.49 < outcome.kl_step < 0.5

    # The reference's curriculum reaches k* = 1 on the 14th update (the exact boundary solution on the
    # 13th), and stays there.
    ks = [50.0, teacher.concentration]
    for _ in range(20):
        outcome = _feed(teacher, teacher.sample(30, rng), np.full(30, 1e4))
        assert outcome.status == "updated"
        assert outcome.kl_step <= 0.5
        ks.append(teacher.concentration)
    assert all(later <= earlier for earlier, later in itertools.pairwise(ks))
    reached = [i for i, k in enumerate(ks) if abs(k - 1.0) < 1e-3]
    assert reached == list(range(14, len(ks)))
    assert ks[13] == pytest.approx(1.0754, abs=2e-3)
    assert teacher.kl_to_target() < 1e-6


def test_return_constraint_binds_inside_the_trust_region() -> None:
    # G proportional to alpha: the importance-weighted return falls as k falls, so the step stops where
    # it meets the bound, chosen here as the hand-computed weighted return at k = 46.
    alphas = np.random.default_rng(5).gamma(50.0, 1 / RATE, size=30)
    returns = 1000.0 * alphas
    grid = np.linspace(43.3, 50.0, 50)
    hand = [_hand_weighted_return(k, 50.0, alphas, returns) for k in grid]
    assert np.all(np.diff(hand) > 0)  # the premise: one crossing, at k = 46
    bound = _hand_weighted_return(46.0, 50.0, alphas, returns)

    # trust-constr stops just inside the feasible set, at 46.021, where the weighted return is 0.03%
    # above the bound.
    teacher = QARLTemperatureTeacher(bound)
    outcome = _feed(teacher, alphas, returns)
    assert outcome.status == "updated"
    assert teacher.concentration == pytest.approx(46.021, abs=2e-3)
    assert teacher.concentration > 46.0
    assert _hand_weighted_return(teacher.concentration, 50.0, alphas, returns) > bound
    assert outcome.weighted_return == pytest.approx(bound, rel=1e-3)


def test_update_never_violates_its_constraints() -> None:
    rng = np.random.default_rng(2024)
    statuses = {"updated": 0, "below_bound": 0, "optimizer_failed": 0}
    moved = 0
    for _ in range(300):
        k_old = float(np.exp(rng.uniform(math.log(0.3), math.log(200.0))))
        max_kl = float(rng.choice([0.01, 0.5, 3.0]))
        bound = float(rng.uniform(-30.0, 40.0))
        teacher = QARLTemperatureTeacher(bound, initial_concentration=k_old, max_kl=max_kl)
        alphas = teacher.sample(30, rng)
        z = (alphas - alphas.mean()) / alphas.std()
        returns = rng.uniform(-20.0, 40.0) + rng.uniform(-15.0, 15.0) * z + rng.normal(0.0, 5.0, 30)
        outcome = _feed(teacher, alphas, returns)
        statuses[outcome.status] += 1
        k_new = teacher.concentration

        assert gamma_kl(k_new, k_old) <= max_kl
        assert (outcome.status == "below_bound") == (returns.mean() < bound)
        if outcome.status == "updated":
            assert _hand_weighted_return(k_new, k_old, alphas, returns) >= bound - 1e-9 * abs(bound)
            assert gamma_kl(k_new, 1.0) <= gamma_kl(k_old, 1.0)
            moved += k_new != k_old
        else:
            assert k_new == k_old
    assert statuses["updated"] > 100 and statuses["below_bound"] > 30 and moved > 100


def _with_optimizer_result(
    monkeypatch: pytest.MonkeyPatch,
    k: float | None = None,
    success: bool = False,
    raises: Exception | None = None,
) -> list[dict]:
    """Make scipy's minimize answer ``k`` (or raise ``raises``) whatever it is asked; returns its calls."""
    calls: list[dict] = []

    def fake_minimize(*args: object, **kwargs: object) -> optimize.OptimizeResult:
        calls.append(kwargs)
        if raises is not None:
            raise raises
        return optimize.OptimizeResult(x=np.array([k]), success=success, message="fake")

    monkeypatch.setattr(qarl_teacher, "minimize", fake_minimize)
    return calls


def _return_bound_case() -> tuple[np.ndarray, np.ndarray, float]:
    """Records whose weighted return rises with k, and a bound that it meets at k = 49 (from k_old = 50)."""
    alphas = np.random.default_rng(5).gamma(50.0, 1 / RATE, size=30)
    returns = 1000.0 * alphas
    bound = _hand_weighted_return(49.0, 50.0, alphas, returns)
    assert _hand_weighted_return(45.0, 50.0, alphas, returns) < bound
    assert _hand_weighted_return(49.5, 50.0, alphas, returns) > bound
    assert gamma_kl(30.0, 50.0) > 0.5  # outside the trust region
    assert gamma_kl(57.0, 1.0) > gamma_kl(50.0, 1.0)  # further from k* = 1
    return alphas, returns, bound


def _update_with_answer(
    monkeypatch: pytest.MonkeyPatch, answer: float, success: bool
) -> tuple[QARLTemperatureTeacher, TeacherUpdate, np.ndarray, np.ndarray]:
    """One update of the return-bound case whose optimiser answers ``answer`` (and ``success``)."""
    alphas, returns, bound = _return_bound_case()
    _with_optimizer_result(monkeypatch, answer, success=success)
    teacher = QARLTemperatureTeacher(bound)
    return teacher, _feed(teacher, alphas, returns), alphas, returns


@pytest.mark.parametrize("answer", [45.0, 49.5, 30.0, 57.0])
def test_a_successful_optimizer_answer_is_taken_as_it_is(
    monkeypatch: pytest.MonkeyPatch, answer: float
) -> None:
    # As in the reference code, success is trusted: not even the constraints are re-checked.
    teacher, outcome, _, _ = _update_with_answer(monkeypatch, answer, success=True)
    assert outcome.status == "updated"
    assert teacher.concentration == answer
    assert teacher.num_updates == 1


def test_an_unsuccessful_answer_that_is_feasible_and_closer_to_the_target_is_taken(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    teacher, outcome, alphas, returns = _update_with_answer(monkeypatch, 49.5, success=False)
    assert outcome.status == "updated"
    assert teacher.concentration == 49.5
    assert outcome.weighted_return == pytest.approx(
        _hand_weighted_return(49.5, 50.0, alphas, returns), rel=1e-9
    )


# 45 breaks the return bound, 30 the trust region; 57 is further from k* = 1 than k_old = 50, and 50
# itself is no closer.
@pytest.mark.parametrize("answer", [45.0, 30.0, 57.0, 50.0])
def test_an_unsuccessful_answer_that_breaks_the_problem_or_does_not_improve_is_dropped(
    monkeypatch: pytest.MonkeyPatch, answer: float
) -> None:
    teacher, outcome, _, returns = _update_with_answer(monkeypatch, answer, success=False)
    assert outcome.status == "optimizer_failed"
    assert teacher.concentration == 50.0
    assert (outcome.new_concentration, outcome.kl_step, outcome.weighted_return) == (
        50.0,
        0.0,
        returns.mean(),
    )
    assert (teacher.num_update_attempts, teacher.num_updates) == (1, 0)


@pytest.mark.parametrize(("answer", "status"), [(5e-9, "optimizer_failed"), (2e-8, "updated")])
def test_an_unsuccessful_answer_below_the_bounds_is_dropped(
    monkeypatch: pytest.MonkeyPatch, answer: float, status: str
) -> None:
    # A contrived problem (k* = 1e-9, a huge trust region) in which only the bounds k >= 1e-8 tell
    # 5e-9 from 2e-8: both meet the constraints and are closer to k* than k_old = 1e-7.
    k_old, k_star, max_kl = 1e-7, 1e-9, 1e12
    assert gamma_kl(k_old, k_star) > 0.01  # so the bounds are given
    for k in (5e-9, 2e-8):
        assert gamma_kl(k, k_old) <= max_kl
        assert gamma_kl(k, k_star) < gamma_kl(k_old, k_star)
    _with_optimizer_result(monkeypatch, answer, success=False)
    teacher = QARLTemperatureTeacher(
        0.0, initial_concentration=k_old, target_concentration=k_star, max_kl=max_kl
    )
    outcome = _feed(teacher, np.full(30, 1e-4), np.full(30, 1.0))  # any k meets the return bound 0
    assert outcome.status == status
    assert teacher.concentration == (answer if status == "updated" else k_old)


@pytest.mark.parametrize("answer", [float("nan"), float("inf"), 0.0, -3.0])
@pytest.mark.parametrize("success", [True, False])
def test_an_answer_that_is_no_concentration_is_dropped(
    monkeypatch: pytest.MonkeyPatch, answer: float, success: bool
) -> None:
    _with_optimizer_result(monkeypatch, answer, success=success)
    teacher = QARLTemperatureTeacher(10.0)
    outcome = _feed(teacher, teacher.sample(30, np.random.default_rng(0)), np.full(30, 1e4))
    assert outcome.status == "optimizer_failed"
    assert teacher.concentration == 50.0


@pytest.mark.parametrize(
    "error",
    [
        ValueError("x0 is infeasible"),
        ZeroDivisionError(),
        FloatingPointError(),
        np.linalg.LinAlgError("singular"),
    ],
)
def test_an_optimizer_error_keeps_k(monkeypatch: pytest.MonkeyPatch, error: Exception) -> None:
    _with_optimizer_result(monkeypatch, raises=error)
    teacher = QARLTemperatureTeacher(10.0)
    outcome = _feed(teacher, teacher.sample(30, np.random.default_rng(0)), np.full(30, 1e4))
    assert outcome.status == "optimizer_failed"
    assert teacher.concentration == 50.0
    assert (teacher.num_pending, teacher.num_update_attempts, teacher.num_updates) == (0, 1, 0)


def test_an_unexpected_error_is_not_swallowed(monkeypatch: pytest.MonkeyPatch) -> None:
    _with_optimizer_result(monkeypatch, raises=RuntimeError("a bug, not a failed optimisation"))
    teacher = QARLTemperatureTeacher(10.0)
    alphas = teacher.sample(30, np.random.default_rng(0))
    for a in alphas[:-1]:
        teacher.record(a, 1e4)
    with pytest.raises(RuntimeError, match="a bug"):
        teacher.record(alphas[-1], 1e4)


def _spy_on_minimize(monkeypatch: pytest.MonkeyPatch) -> list[dict]:
    """Record the keyword arguments of every call to the real minimize."""
    calls: list[dict] = []
    real = qarl_teacher.minimize

    def spy(*args: object, **kwargs: object) -> optimize.OptimizeResult:
        calls.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(qarl_teacher, "minimize", spy)
    return calls


def test_the_optimizer_is_called_as_the_reference_calls_it(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = _spy_on_minimize(monkeypatch)
    teacher = QARLTemperatureTeacher(10.0)
    _feed(teacher, teacher.sample(30, np.random.default_rng(0)), np.full(30, 1e4))
    (kwargs,) = calls
    assert kwargs["method"] == "trust-constr"
    assert kwargs["jac"] is True
    assert kwargs["options"] == {"gtol": 1e-4, "xtol": 1e-6}
    np.testing.assert_array_equal(kwargs["x0"], [50.0])
    trust_region, performance = kwargs["constraints"]
    assert (trust_region.lb, trust_region.ub, trust_region.keep_feasible) == (-np.inf, 0.5, True)
    assert (performance.lb, performance.ub, performance.keep_feasible) == (10.0, np.inf, True)
    assert trust_region.fun(np.array([45.0])) == gamma_kl(45.0, 50.0)


@pytest.mark.parametrize("k_old", [50.0, 1.2, 0.85, 1.1, 1.05, 0.95, 1.0])
def test_bounds_are_given_only_while_far_from_the_target(
    monkeypatch: pytest.MonkeyPatch, k_old: float
) -> None:
    calls = _spy_on_minimize(monkeypatch)
    teacher = QARLTemperatureTeacher(10.0, initial_concentration=k_old)
    _feed(teacher, teacher.sample(30, np.random.default_rng(0)), np.full(30, 1e4))
    (kwargs,) = calls
    far = gamma_kl(k_old, 1.0) > 0.01
    assert far == (k_old in (50.0, 1.2, 0.85))  # KL(0.85 || 1) = 0.0217, KL(1.1 || 1) = 0.0075
    if far:
        bounds = kwargs["bounds"]
        assert (bounds.lb, bounds.ub, bool(bounds.keep_feasible)) == (1e-8, np.inf, True)
    else:
        assert kwargs["bounds"] is None


def test_trust_constr_warning_on_a_zero_gradient_change_is_silenced() -> None:
    # With a tiny trust region trust-constr's quasi-Newton update warns "delta_grad == 0.0" here;
    # the teacher ignores that warning (inside the update only) and still moves k.
    teacher = QARLTemperatureTeacher(10.0, initial_concentration=1100.0, max_kl=1e-9)
    rng = np.random.default_rng(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(3):
            outcome = _feed(teacher, teacher.sample(30, rng), np.full(30, 1e4))
            assert outcome.status == "updated"
            assert outcome.new_concentration < outcome.old_concentration
    assert 1099.999 < teacher.concentration < 1100.0
    # Not a process-wide filter: none of the installed filters names that message.
    assert not any(f[1] is not None and "delta_grad" in f[1].pattern for f in warnings.filters)


def test_state_round_trip_through_pickle_and_json() -> None:
    rng = np.random.default_rng(8)
    teacher = QARLTemperatureTeacher(10.0)
    _feed(teacher, teacher.sample(30, rng), np.full(30, 50.0))
    alphas = teacher.sample(30, rng)
    returns = rng.uniform(20.0, 60.0, 30)
    for a, g in zip(alphas[:17], returns[:17], strict=True):
        teacher.record(a, g)

    state = teacher.state_dict()
    assert json.loads(json.dumps(state)) == state
    restored = QARLTemperatureTeacher(10.0)
    restored.load_state_dict(pickle.loads(pickle.dumps(state)))
    assert restored.state_dict() == state
    assert restored.concentration == teacher.concentration
    assert (restored.num_pending, restored.num_records) == (17, 47)

    for a, g in zip(alphas[17:], returns[17:], strict=True):
        original_outcome, restored_outcome = teacher.record(a, g), restored.record(a, g)
    assert original_outcome == restored_outcome
    assert original_outcome.status == "updated"
    assert restored.concentration == teacher.concentration < original_outcome.old_concentration


def test_for_task_uses_the_paper_bounds() -> None:
    assert PERFORMANCE_LOWER_BOUNDS == {"cartpole": 10.0, "walker": 10.0, "hopper": 5.0, "cheetah": 40.0}
    teacher = QARLTemperatureTeacher.for_task("cheetah", update_every=10)
    assert (teacher.performance_lower_bound, teacher.update_every) == (40.0, 10)
    with pytest.raises(ValueError, match=r"Unknown task 'pendulum': expected one of \['cartpole'"):
        QARLTemperatureTeacher.for_task("pendulum")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"initial_concentration": 0.0}, r"initial_concentration=0.0 must be a finite number > 0"),
        ({"target_concentration": float("nan")}, r"target_concentration=nan must be a finite number > 0"),
        ({"rate": -1000.0}, r"rate=-1000.0 must be a finite number > 0"),
        ({"max_kl": 0.0}, r"max_kl=0.0 must be a finite number > 0"),
        ({"update_every": 0}, r"update_every=0 must be an integer >= 1"),
        ({"update_every": 2.5}, r"update_every=2.5 must be an integer >= 1"),
        ({"performance_lower_bound": float("inf")}, r"performance_lower_bound=inf must be a finite number"),
        ({"performance_lower_bound": "x"}, r"performance_lower_bound='x' must be a finite number"),
        ({"rate": "x"}, r"rate='x' must be a finite number > 0"),
        ({"max_kl": None}, r"max_kl=None must be a finite number > 0"),
    ],
)
def test_bad_hyperparameters_are_named(kwargs: dict, message: str) -> None:
    arguments = {"performance_lower_bound": 10.0, **kwargs}
    with pytest.raises(ValueError, match=message):
        QARLTemperatureTeacher(**arguments)


@pytest.mark.parametrize(
    ("alpha", "g", "message"),
    [
        (0.0, 1.0, r"alpha=0.0 must be finite and > 0"),
        (-0.01, 1.0, r"alpha=-0.01 must be finite and > 0"),
        (0.01, float("nan"), r"G=nan must be finite"),
        (0.01, float("-inf"), r"G=-inf must be finite"),
    ],
)
def test_bad_records_are_rejected_and_not_stored(alpha: float, g: float, message: str) -> None:
    teacher = QARLTemperatureTeacher(10.0)
    with pytest.raises(ValueError, match=message):
        teacher.record(alpha, g)
    assert teacher.num_pending == 0


def test_bad_sample_size_and_bad_state_are_rejected() -> None:
    teacher = QARLTemperatureTeacher(10.0)
    with pytest.raises(ValueError, match=r"n=-1 must be an integer >= 0"):
        teacher.sample(-1, np.random.default_rng(0))
    state = teacher.state_dict()
    with pytest.raises(ValueError, match=r"state has 1 alphas but 0 returns"):
        teacher.load_state_dict({**state, "alphas": [0.01]})
    with pytest.raises(ValueError, match=r"concentration=-2.0 must be a finite number > 0"):
        teacher.load_state_dict({**state, "concentration": -2.0})
    assert teacher.state_dict() == state
