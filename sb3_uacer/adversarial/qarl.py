"""QARL (Reddi et al., ICLR 2024): a quantal adversary whose temperature follows a curriculum.

Each iteration draws ``episodes_per_agent`` temperatures from the teacher's Gamma(k, 1000); the
adversary's episodes use them in order, then the protagonist's episodes reuse the same ones. The
temperature is appended to both agents' observations (``TemperatureEnv``) and is the adversary's
per-sample entropy coefficient (``UACERSAC(ent_coef="observation")``, or SB3's ``SAC`` with
``ObservationTemperaturePolicy``). After each phase, the adversary's as well as the protagonist's,
the pairs (temperature, discounted protagonist return) go to the teacher, which moves k towards
1 once 30 records are pending at the end of an iteration, on all of them, when the protagonist is
good enough (see ``QARLTemperatureTeacher``). As in the reference experiment (``qarl_experiment.py``
of AryamanReddi99/quantal-adversarial-rl, whose teacher buffer collects both phases' episodes and is
read after each iteration), that is 10 records per iteration at 5 + 5 episodes, so k can move after
iterations 3, 6, 9, ...; at 4 + 4 episodes the first update takes the 32 records of 4 iterations.
In the adversary's phase the protagonist's return is summed from the shared task reward ``r`` (the
trainer's ``PhaseCallback``), not from the adversary's ``-r``.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_uacer.adversarial.methods import METHODS, RARL, AgentName, Phase
from sb3_uacer.adversarial.qarl_teacher import PERFORMANCE_LOWER_BOUNDS, QARLTemperatureTeacher
from sb3_uacer.common.checks import check_count, is_number
from sb3_uacer.common.observation_temperature import uses_observation_temperature
from sb3_uacer.envs.temperature import TemperatureEnv

if TYPE_CHECKING:
    from sb3_uacer.adversarial.trainer import AdversarialTrainer

TEACHER_TASKS = {
    "CartpoleSwingupSparse": "cartpole",
    "WalkerRun": "walker",
    "HopperHop": "hopper",
    "CheetahRun": "cheetah",
    "CartpoleSwingup": "cartpole",  # [choice] the dense swing-up keeps cartpole's bound
}
"""Which of the paper's performance lower bounds (Table II) belongs to which task."""
TEACHER_ARGUMENTS = tuple(
    name for name in inspect.signature(QARLTemperatureTeacher).parameters if name != "performance_lower_bound"
)
"""The keys of ``teacher_kwargs``: the teacher's arguments but the bound, which is QARL's own."""


class QARL(RARL):
    """RARL's alternation with QARL's temperature curriculum for the adversary.

    :param performance_lower_bound: the teacher's bound on the protagonist's discounted return;
        ``None``: the paper's value for the task (cartpole 10, walker 10, hopper 5, cheetah 40)
    :param teacher_kwargs: further ``QARLTemperatureTeacher`` arguments (concentrations, rate, KL bound)
    :param seed: seeds the temperature draws (an integer >= 0); ``None``: the trainer's seed
    """

    name = "qarl"

    def __init__(
        self,
        performance_lower_bound: float | None = None,
        teacher_kwargs: dict[str, Any] | None = None,
        seed: int | None = None,
    ) -> None:
        if performance_lower_bound is not None and not (
            is_number(performance_lower_bound) and math.isfinite(performance_lower_bound)
        ):
            raise ValueError(
                "performance_lower_bound must be None (the paper's value for the task) or a finite number, "
                f"got {performance_lower_bound!r}"
            )
        self.performance_lower_bound = performance_lower_bound
        self.teacher_kwargs = _teacher_kwargs(teacher_kwargs)
        self.seed = None if seed is None else check_count("seed", seed, minimum=0)
        self.teacher: QARLTemperatureTeacher | None = None
        self.rng: np.random.Generator | None = None
        self.temperatures: list[float] = []
        self._last_phase: Phase | None = None  # the teacher's update waits for the iteration's end

    def check_settings(self, task_name: str, settings: Mapping[AgentName, Mapping[str, Any]]) -> None:
        """A bound for ``task_name`` (given, or the paper's) and an adversary with ``ent_coef: observation``."""
        self._lower_bound(task_name)
        ent_coef = settings["adversary"].get("ent_coef", "auto")
        if ent_coef != "observation":
            raise ValueError(
                "QARL's adversary takes its entropy temperature from the observation: adversary.ent_coef "
                f"must be 'observation', got {ent_coef!r}"
            )

    def setup(self, trainer: AdversarialTrainer) -> None:
        # QARL needs an adversary, which the trainer checked (with its view) before any hook runs
        assert trainer.adversary is not None and trainer.adversary_view is not None
        for agent, view in (("protagonist", trainer.protagonist_view), ("adversary", trainer.adversary_view)):
            if not isinstance(view.shared_env, TemperatureEnv):
                raise ValueError(
                    f"QARL appends the temperature to both observations: build the {agent}'s view on "
                    "TemperatureEnv, e.g. ProtagonistView(lambda: TemperatureEnv(make_shared_env(task)))"
                )
        if not uses_observation_temperature(trainer.adversary):
            raise ValueError(
                "QARL's adversary takes its entropy temperature from the observation: use "
                "UACERSAC(..., ent_coef='observation') or SB3's SAC(ObservationTemperaturePolicy, ..., "
                "ent_coef=1.0) for the adversary"
            )
        if self.teacher is None:
            self.teacher = self._make_teacher(trainer.protagonist_view.shared_env.task_name)
        if self.rng is None:
            self.rng = np.random.default_rng(self.seed if self.seed is not None else trainer.seed)

    def _lower_bound(self, task_name: str) -> float:
        """The teacher's bound: the one given, else the paper's for ``task_name``."""
        if self.performance_lower_bound is not None:
            return self.performance_lower_bound
        if task_name not in TEACHER_TASKS:
            raise ValueError(
                f"QARL has no paper performance lower bound for task {task_name!r} (it has "
                f"{sorted(TEACHER_TASKS)}): pass method_kwargs=dict(performance_lower_bound=...)"
            )
        return PERFORMANCE_LOWER_BOUNDS[TEACHER_TASKS[task_name]]

    def _make_teacher(self, task_name: str) -> QARLTemperatureTeacher:
        self.performance_lower_bound = self._lower_bound(task_name)
        return QARLTemperatureTeacher(self.performance_lower_bound, **self.teacher_kwargs)

    def phases(self, trainer: AdversarialTrainer, iteration: int) -> list[Phase]:
        assert self.teacher is not None and self.rng is not None, "setup() comes first"
        self.temperatures = self.teacher.sample(trainer.episodes_per_agent, self.rng).tolist()
        phases = super().phases(trainer, iteration)
        self._last_phase = phases[-1]
        return phases

    def on_phase_start(self, trainer: AdversarialTrainer, phase: Phase, iteration: int) -> None:
        view = trainer.protagonist_view if phase.agent == "protagonist" else trainer.adversary_view
        assert view is not None and isinstance(view.shared_env, TemperatureEnv), "setup() comes first"
        view.shared_env.schedule(self.temperatures)

    def on_phase_end(
        self,
        trainer: AdversarialTrainer,
        phase: Phase,
        iteration: int,
        episode_returns: list[float],
        discounted_returns: list[float],
    ) -> None:
        assert self.teacher is not None, "setup() comes first"
        for temperature, discounted_return in zip(self.temperatures, discounted_returns, strict=True):
            self.teacher.record(temperature, discounted_return, update=False)
        update = self.teacher.update_if_due() if phase is self._last_phase else None
        if update is not None:
            trainer.protagonist.logger.record("qarl/teacher_status", update.status)
        trainer.protagonist.logger.record("qarl/concentration", self.teacher.concentration)
        trainer.protagonist.logger.record("qarl/mean_temperature", self.teacher.mean_temperature)

    def state_dict(self) -> dict[str, Any]:
        return {
            "performance_lower_bound": self.performance_lower_bound,
            "teacher_kwargs": self.teacher_kwargs,
            "seed": self.seed,
            "teacher": None if self.teacher is None else self.teacher.state_dict(),
            "rng": None if self.rng is None else self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.performance_lower_bound = state["performance_lower_bound"]
        self.teacher_kwargs = dict(state["teacher_kwargs"])
        self.seed = state["seed"]
        if state["teacher"] is not None:
            self.teacher = QARLTemperatureTeacher(self.performance_lower_bound, **self.teacher_kwargs)
            self.teacher.load_state_dict(state["teacher"])
        if state["rng"] is not None:
            self.rng = np.random.default_rng()
            self.rng.bit_generator.state = state["rng"]


def _teacher_kwargs(kwargs: Mapping[str, Any] | None) -> dict[str, Any]:
    """``kwargs`` as a dict, checked by the teacher's constructor (with a stand-in bound: the task's is
    known only at ``setup``); anything it refuses is a ValueError that names ``teacher_kwargs``."""
    if kwargs is None:
        return {}
    if not isinstance(kwargs, Mapping):
        raise ValueError(
            f"teacher_kwargs must be None or a mapping of QARLTemperatureTeacher arguments, got {kwargs!r}"
        )
    unknown = [key for key in kwargs if key not in TEACHER_ARGUMENTS]
    if unknown:
        raise ValueError(
            f"teacher_kwargs: unknown key {unknown[0]!r}; allowed: {', '.join(sorted(TEACHER_ARGUMENTS))}"
        )
    try:
        QARLTemperatureTeacher(0.0, **kwargs)
    except ValueError as error:
        raise ValueError(f"teacher_kwargs: {error}") from None
    return dict(kwargs)


METHODS[QARL.name] = QARL
