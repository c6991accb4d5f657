"""QARL's self-paced curriculum over the adversary's entropy temperature.

QARL (Reddi et al., ICLR 2024) draws the adversary's temperature alpha per episode from
Gamma(concentration k, rate r) and moves k from k0 = 50 (mean 0.05, a nearly random adversary)
towards k* = 1 (mean 0.001, a nearly rational one) only as fast as the protagonist keeps up: a
self-paced step (Klink et al., 2020) that minimises KL(Gamma(k) || Gamma(k*)) subject to a trust
region KL(Gamma(k) || Gamma(k_old)) <= max_kl and an importance-weighted estimate of the protagonist's
return under the new distribution staying above a per-task lower bound.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy.optimize import Bounds, NonlinearConstraint, minimize
from scipy.special import digamma, gammaln, polygamma

from sb3_uacer.common.checks import is_integer, is_number

# Paper Table II, "performance lower bound" (the QARL code's comments give other numbers for hopper and
# cheetah; the paper is the spec here).
PERFORMANCE_LOWER_BOUNDS: dict[str, float] = {
    "cartpole": 10.0,
    "walker": 10.0,
    "hopper": 5.0,
    "cheetah": 40.0,
}

# The reference code's trust-constr settings: its termination tolerances on the Lagrangian's gradient and
# on the step, the lower bound on k it imposes while the curriculum is still far from k* (its
# ``conc_lower_bound``), and how far that is (its ``target_kl_threshold``, on KL(Gamma(k_old) || Gamma(k*))).
TRUST_CONSTR_GTOL = 1e-4
TRUST_CONSTR_XTOL = 1e-6
MIN_CONCENTRATION = 1e-8
TARGET_KL_THRESHOLD = 0.01

# trust-constr's quasi-Newton Hessian warns when a step left the gradient unchanged (seen only with a
# tiny max_kl, ~1e-9) and then skips that Hessian update, which says nothing about the answer. Ignored,
# by message, inside the update only.
_HARMLESS_TRUST_CONSTR_WARNINGS = (r"delta_grad == 0\.0",)

UpdateStatus = Literal["updated", "below_bound", "optimizer_failed"]


def gamma_kl(a: float, b: float) -> float:
    """KL(Gamma(a, r) || Gamma(b, r)) for two concentrations and one shared rate r (r cancels out).

    Closed form: (a - b) psi(a) - ln Gamma(a) + ln Gamma(b).
    """
    return float((a - b) * digamma(a) - gammaln(a) + gammaln(b))


def _gamma_kl_grad(a: float, b: float) -> float:
    """d/da of gamma_kl(a, b) = (a - b) psi'(a): zero at a = b, and its sign is that of a - b."""
    return float((a - b) * polygamma(1, a))


@dataclass(frozen=True)
class TeacherUpdate:
    """What one curriculum update attempt did, for the trainer to log.

    :param status: "updated" (the optimiser's answer was accepted: it reported success, or it did not
        but its answer meets both constraints and is closer to k* than k_old; k may equal k_old, e.g. at
        the target), "below_bound" (plain mean return under the bound, k kept), "optimizer_failed"
        (k kept: the optimiser raised, its answer was not a finite k > 0, or it reported no success
        and its answer broke a constraint or the bounds or was not closer to k* than k_old)
    :param old_concentration: k before the attempt
    :param new_concentration: k after the attempt
    :param mean_return: plain mean of the recorded returns
    :param weighted_return: importance-weighted mean return at the new k (equals mean_return if k kept)
    :param kl_step: KL(Gamma(new k) || Gamma(old k))
    :param kl_to_target: KL(Gamma(new k) || Gamma(k*))
    """

    status: UpdateStatus
    old_concentration: float
    new_concentration: float
    mean_return: float
    weighted_return: float
    kl_step: float
    kl_to_target: float


class QARLTemperatureTeacher:
    """Gamma(k, rate) temperature curriculum with QARL's constrained self-paced update of k.

    Use: ``sample(n, rng)`` the temperatures of the next episodes, ``record(alpha, G)`` each finished
    episode's temperature and the protagonist's discounted return. Every ``update_every`` records the
    teacher tries to update k, solving::

        min_k KL(Gamma(k) || Gamma(k*))
        s.t.  KL(Gamma(k) || Gamma(k_old)) <= max_kl
              mean_n [p_k(alpha_n) / p_k_old(alpha_n)] * G_n >= performance_lower_bound

    but only when the plain mean of the G_n already meets the bound (which makes k_old feasible);
    otherwise k stays. It solves this as the QARL reference code does, so as to reproduce its
    curriculum: with scipy's trust-constr from k_old, at the reference's tolerances (gtol 1e-4,
    xtol 1e-6), both constraints kept feasible throughout, and the bounds k >= 1e-8 given only while
    KL(Gamma(k_old) || Gamma(k*)) > 0.01 (none near the target). trust-constr's interior-point iterates
    stop slightly inside the trust region rather than on its boundary (from k = 50 with a return bound
    that does not bind: 43.314, not the exact 43.294), and that is the reference's curriculum; the exact
    boundary solution reaches k* one update earlier. An answer the optimiser reports as a success is
    taken as it is; one it does not is taken only if it meets both constraints (and the bounds, if
    given) and is closer to k* than k_old (**[choice]**: the reference's check there compares the
    objective with its (value, gradient) pair and raises). Otherwise, or if the optimiser raises a
    numerical error, or if its answer is not a finite k > 0 (a Gamma needs one), k stays. Other
    errors propagate (**[choice]**: the reference keeps k on any exception, which would hide a bug).
    The importance ratio is computed in log space (the -rate * alpha terms cancel for equal rates)
    and the weighted mean with the largest log ratio factored out, as in log-sum-exp.

    Records are cleared after every attempt, whatever its outcome, as QARL's buffer (reset on read)
    does. This is also what keeps the estimate valid: the records were sampled under k_old, and after k
    changes they would need their own sampling density in the ratio.

    :param performance_lower_bound: the return bound (paper: cartpole 10, walker 10, hopper 5,
        cheetah 40; see ``PERFORMANCE_LOWER_BOUNDS`` and ``for_task``)
    :param initial_concentration: k0 (paper 50), > 0
    :param target_concentration: k* (paper 1), > 0
    :param rate: the fixed Gamma rate (paper 1000), > 0
    :param max_kl: trust-region bound on KL(Gamma(k) || Gamma(k_old)) (paper 0.5), > 0
    :param update_every: number of records per update attempt (paper 30), >= 1
    """

    def __init__(
        self,
        performance_lower_bound: float,
        initial_concentration: float = 50.0,
        target_concentration: float = 1.0,
        rate: float = 1000.0,
        max_kl: float = 0.5,
        update_every: int = 30,
    ) -> None:
        _check_positive("initial_concentration", initial_concentration)
        _check_positive("target_concentration", target_concentration)
        _check_positive("rate", rate)
        _check_positive("max_kl", max_kl)
        if not (is_number(performance_lower_bound) and np.isfinite(performance_lower_bound)):
            raise ValueError(f"performance_lower_bound={performance_lower_bound!r} must be a finite number")
        if not is_integer(update_every) or update_every < 1:
            raise ValueError(f"update_every={update_every!r} must be an integer >= 1")
        self.performance_lower_bound = float(performance_lower_bound)
        self.target_concentration = float(target_concentration)
        self.rate = float(rate)
        self.max_kl = float(max_kl)
        self.update_every = int(update_every)
        self._concentration = float(initial_concentration)
        self._alphas: list[float] = []
        self._returns: list[float] = []
        self.num_records = 0
        self.num_update_attempts = 0
        self.num_updates = 0

    @classmethod
    def for_task(cls, task: str, **kwargs: Any) -> QARLTemperatureTeacher:
        """A teacher with the paper's performance lower bound for ``task``, a PERFORMANCE_LOWER_BOUNDS key."""
        if task not in PERFORMANCE_LOWER_BOUNDS:
            raise ValueError(f"Unknown task {task!r}: expected one of {sorted(PERFORMANCE_LOWER_BOUNDS)}")
        return cls(PERFORMANCE_LOWER_BOUNDS[task], **kwargs)

    @property
    def concentration(self) -> float:
        """The current concentration k."""
        return self._concentration

    @property
    def mean_temperature(self) -> float:
        """E[alpha] = k / rate under the current distribution."""
        return self._concentration / self.rate

    @property
    def num_pending(self) -> int:
        """Records collected since the last update attempt."""
        return len(self._alphas)

    def kl_to_target(self) -> float:
        """KL(Gamma(k) || Gamma(k*)), the curriculum's distance still to go."""
        return gamma_kl(self._concentration, self.target_concentration)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Draw ``n`` per-episode temperatures from Gamma(k, rate)."""
        if not is_integer(n) or n < 0:
            raise ValueError(f"n={n!r} must be an integer >= 0")
        return rng.gamma(shape=self._concentration, scale=1.0 / self.rate, size=int(n))

    def record(self, alpha: float, discounted_return: float, update: bool = True) -> TeacherUpdate | None:
        """Store one episode; with ``update``, every ``update_every``-th record attempts the update and
        returns its outcome (``update=False`` leaves the attempt to ``update_if_due``)."""
        alpha, discounted_return = _check_record(alpha, discounted_return)
        self._alphas.append(alpha)
        self._returns.append(discounted_return)
        self.num_records += 1
        return self.update_if_due() if update else None

    def update_if_due(self) -> TeacherUpdate | None:
        """Attempt the update on all pending records once they are at least ``update_every``."""
        if len(self._alphas) < self.update_every:
            return None
        return self._update()

    def _update(self) -> TeacherUpdate:
        """One curriculum step on the pending records (see the class docstring), which it then clears."""
        alphas = np.asarray(self._alphas)
        returns = np.asarray(self._returns)
        self._alphas.clear()
        self._returns.clear()
        self.num_update_attempts += 1

        k_old = self._concentration
        mean_return = float(returns.mean())
        if mean_return < self.performance_lower_bound:
            return self._outcome("below_bound", k_old, mean_return, mean_return)

        log_ratio_base = np.log(self.rate) + np.log(alphas)

        def importance_mean(k: float, values: np.ndarray) -> float:
            # mean_n [p_k(a_n) / p_k_old(a_n)] v_n from the log ratios
            # l_n = (k - k_old)(ln rate + ln a_n) - ln Gamma(k) + ln Gamma(k_old), with the largest l_n
            # factored out as in log-sum-exp, so that no single ratio overflows. At k = k_old every l_n
            # is 0 and this is exactly the plain mean, so k_old is exactly as feasible as the gate found.
            log_ratio = (k - k_old) * log_ratio_base - gammaln(k) + gammaln(k_old)
            shift = log_ratio.max()
            return float(np.exp(shift) * np.mean(np.exp(log_ratio - shift) * values))

        def weighted_return(k: float) -> float:
            return importance_mean(k, returns)

        def weighted_return_grad(k: float) -> float:
            # d/dk ln p_k(a) = ln rate + ln a - psi(k)
            return importance_mean(k, returns * (log_ratio_base - digamma(k)))

        k_star = self.target_concentration
        bound = self.performance_lower_bound
        trust_region = NonlinearConstraint(
            lambda x: gamma_kl(x[0], k_old),  # type: ignore[arg-type, return-value]  # scipy takes a scalar (np.atleast_1d); its stub wants a vector
            -np.inf,
            self.max_kl,
            jac=lambda x: np.array([[_gamma_kl_grad(x[0], k_old)]]),
            keep_feasible=True,
        )
        performance = NonlinearConstraint(
            lambda x: weighted_return(x[0]),  # type: ignore[arg-type, return-value]  # scipy takes a scalar (np.atleast_1d); its stub wants a vector
            bound,
            np.inf,
            jac=lambda x: np.array([[weighted_return_grad(x[0])]]),
            keep_feasible=True,
        )
        use_bounds = gamma_kl(k_old, k_star) > TARGET_KL_THRESHOLD
        bounds = Bounds(MIN_CONCENTRATION, np.inf, keep_feasible=True) if use_bounds else None
        # As in the reference, a start below the bounds (only an initial k < 1e-8 can be) is clipped to them.
        x0 = np.array([max(k_old, MIN_CONCENTRATION) if use_bounds else k_old])

        def kl_to_target(x: np.ndarray) -> tuple[float, np.ndarray]:
            """The objective and its gradient (``jac=True``)."""
            return gamma_kl(x[0], k_star), np.array([_gamma_kl_grad(x[0], k_star)])

        try:
            with warnings.catch_warnings():
                for message in _HARMLESS_TRUST_CONSTR_WARNINGS:
                    warnings.filterwarnings("ignore", message=message, category=UserWarning)
                result = minimize(
                    kl_to_target,
                    x0=x0,
                    jac=True,
                    method="trust-constr",
                    bounds=bounds,
                    constraints=[trust_region, performance],
                    options={"gtol": TRUST_CONSTR_GTOL, "xtol": TRUST_CONSTR_XTOL},
                )
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            return self._outcome("optimizer_failed", k_old, mean_return, mean_return)

        k_new = float(np.ravel(result.x)[0])
        if not (np.isfinite(k_new) and k_new > 0.0):
            return self._outcome("optimizer_failed", k_old, mean_return, mean_return)
        if not result.success:
            acceptable = (
                (not use_bounds or k_new >= MIN_CONCENTRATION)
                and gamma_kl(k_new, k_old) <= self.max_kl
                and weighted_return(k_new) >= bound
                and gamma_kl(k_new, k_star) < gamma_kl(k_old, k_star)
            )
            if not acceptable:
                return self._outcome("optimizer_failed", k_old, mean_return, mean_return)
        self._concentration = k_new
        self.num_updates += 1
        return self._outcome("updated", k_old, mean_return, weighted_return(k_new))

    def _outcome(
        self, status: UpdateStatus, k_old: float, mean_return: float, weighted: float
    ) -> TeacherUpdate:
        k_new = self._concentration
        return TeacherUpdate(
            status=status,
            old_concentration=k_old,
            new_concentration=k_new,
            mean_return=mean_return,
            weighted_return=weighted,
            kl_step=gamma_kl(k_new, k_old),
            kl_to_target=gamma_kl(k_new, self.target_concentration),
        )

    def state_dict(self) -> dict[str, Any]:
        """k, the pending records and the counters as plain Python values (picklable, JSON-able)."""
        return {
            "concentration": self._concentration,
            "alphas": list(self._alphas),
            "returns": list(self._returns),
            "num_records": self.num_records,
            "num_update_attempts": self.num_update_attempts,
            "num_updates": self.num_updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` returned; hyperparameters come from the constructor."""
        concentration = float(state["concentration"])
        _check_positive("concentration", concentration)
        if len(state["alphas"]) != len(state["returns"]):
            raise ValueError(f"state has {len(state['alphas'])} alphas but {len(state['returns'])} returns")
        records = [_check_record(a, g) for a, g in zip(state["alphas"], state["returns"], strict=True)]
        self._concentration = concentration
        self._alphas = [a for a, _ in records]
        self._returns = [g for _, g in records]
        self.num_records = int(state["num_records"])
        self.num_update_attempts = int(state["num_update_attempts"])
        self.num_updates = int(state["num_updates"])


def _check_positive(name: str, value: float) -> None:
    if not (is_number(value) and np.isfinite(value) and value > 0.0):
        raise ValueError(f"{name}={value!r} must be a finite number > 0")


def _check_record(alpha: float, discounted_return: float) -> tuple[float, float]:
    alpha, discounted_return = float(alpha), float(discounted_return)
    if not (np.isfinite(alpha) and alpha > 0.0):
        raise ValueError(f"temperature alpha={alpha} must be finite and > 0 (a Gamma sample)")
    if not np.isfinite(discounted_return):
        raise ValueError(f"discounted return G={discounted_return} must be finite")
    return alpha, discounted_return
