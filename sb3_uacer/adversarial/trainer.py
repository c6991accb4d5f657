"""The adversarial trainer: alternately freeze one SB3 model and let the other learn (Algorithm 1).

Each model learns on its own single-agent view of an adversary-enabled env (``ProtagonistView``,
``AdversaryView``): the trainer makes each model the other view's frozen opponent, so during one
agent's phase the other takes no gradient step and writes no transition; it is only asked for
actions. Each model keeps its own replay buffer, filled only in its own phases.
"""

from __future__ import annotations

import importlib.util
import json
import os
import random
import shutil
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import HumanOutputFormat, Logger, make_output_format
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.utils import get_latest_run_id
from stable_baselines3.common.vec_env import DummyVecEnv
from tqdm.auto import tqdm

from sb3_uacer.adversarial.callbacks import IterationCallback, PhaseCallback, StopRecorder
from sb3_uacer.adversarial.methods import AdversarialMethod, AgentName, Phase, make_method
from sb3_uacer.common.checks import check_bool, check_count, check_kwargs
from sb3_uacer.common.files import publish, share_like_open, write_atomic
from sb3_uacer.common.precision import PrecisionFallbackWarning
from sb3_uacer.common.registry import class_path, import_class
from sb3_uacer.common.replay_checkpoint import ReplayCheckpointer
from sb3_uacer.envs import AdversarialEnv, AdversaryView, OpponentView, ProtagonistView

LATEST = "LATEST"
"""File in a checkpoint folder naming the newest complete checkpoint."""
DEFAULT_LOG_FORMATS = ("csv", "tensorboard") if importlib.util.find_spec("tensorboard") else ("csv",)
"""The loggers' formats: tensorboard is optional, as in SB3 (``pip install tensorboard``)."""

CHECKPOINT_FORMAT = 2
"""Version of the checkpoint layout: 1 pickled the replay buffers (SB3's ``save_replay_buffer``),
2 stores them as segments (``sb3_uacer.common.replay_checkpoint``); ``load`` reads both."""

EnvSpec = str | Callable[[], AdversarialEnv]


def _view_of(model: OffPolicyAlgorithm, role: type[OpponentView], agent: str) -> OpponentView:
    env = model.get_env()
    if not isinstance(env, DummyVecEnv) or env.num_envs != 1:
        if env is None:
            got = "a model without an env (load it with env=<the view>)"
        elif isinstance(env, DummyVecEnv):
            got = f"a DummyVecEnv of {env.num_envs} envs: the trainer runs one env per agent"
        else:
            got = f"a {type(env).__name__} (VecEnv wrappers such as VecNormalize are not supported)"
        raise ValueError(
            f"the {agent} must learn on one environment (a DummyVecEnv of one {role.__name__}), got {got}"
        )
    wrapper = env.envs[0]
    while isinstance(wrapper, gym.Wrapper):
        if isinstance(wrapper, gym.ObservationWrapper | gym.ActionWrapper):
            raise ValueError(
                f"the {agent}'s {role.__name__} is wrapped in {type(wrapper).__name__}, which changes its "
                "observations or actions: as the other agent's frozen opponent the model acts on the "
                "view's own observations, which it would never have trained on; leave observation and "
                "action wrappers out (Monitor, TimeLimit and reward wrappers are fine)"
            )
        wrapper = wrapper.env
    view = env.envs[0].unwrapped
    article = "an" if role.__name__[0] in "AEIOU" else "a"
    if not isinstance(view, role):
        raise ValueError(
            f"the {agent}'s env must be {article} {role.__name__} of an adversary-enabled env (see sb3_uacer.envs), "
            f"got {type(view).__name__}"
        )
    return view


TASK_SETTINGS = ("task_name", "max_force", "horizon", "bodies", "force_axes")
"""What the two views' tasks must share and a checkpoint records (``bodies``, ``force_axes``: MuJoCo
tasks only)."""


def _task_settings(*envs: AdversarialEnv) -> dict[str, tuple[Any, ...]]:
    """Each of ``TASK_SETTINGS`` as the envs have it (None where one has no such setting)."""
    return {name: tuple(_json_value(getattr(env, name, None)) for env in envs) for name in TASK_SETTINGS}


def _json_value(value: Any) -> Any:
    """A setting as ``trainer.json`` gives it back (tuples are lists there)."""
    return list(value) if isinstance(value, tuple) else value


def _check_saved_task(folder: Path, saved: dict[str, Any], env: AdversarialEnv) -> None:
    """Refuse to resume a checkpoint on another task, or one set up otherwise than it was trained on."""
    trained_on = saved.get("task_name", env.task_name)  # checkpoints from before the name have none
    if trained_on != env.task_name:
        raise ValueError(
            f"{folder} was trained on {trained_on}, the env given to load() is {env.task_name}: "
            "load it with the run's task"
        )
    for name, (now,) in _task_settings(env).items():
        if name in saved and saved[name] != now:
            raise ValueError(
                f"{folder} was trained on {trained_on} with {name} {saved[name]!r}, the env given to "
                f"load() has {now!r}: load it with the run's settings"
            )


def _check_callbacks(callbacks: Sequence[Any], protagonist_callback: Any, adversary_callback: Any) -> None:
    """Callbacks of the wrong kind fail here, not with an ``AttributeError`` after an iteration."""
    for callback in callbacks:
        if not callable(getattr(callback, "on_iteration_end", None)):
            hint = (
                ": it is an SB3 callback, which runs inside each learn() of an agent: pass it as "
                "protagonist_callback= (or adversary_callback=)"
                if isinstance(callback, BaseCallback)
                else ""
            )
            raise TypeError(
                "callbacks= takes iteration callbacks (IterationCallback, or objects with "
                f"on_iteration_end(trainer, iteration)), got {type(callback).__name__}{hint}"
            )
    for agent, given in (("protagonist", protagonist_callback), ("adversary", adversary_callback)):
        for callback in given if isinstance(given, list) else [] if given is None else [given]:
            if not isinstance(callback, BaseCallback):
                hint = (
                    ": an iteration callback goes in callbacks="
                    if callable(getattr(callback, "on_iteration_end", None))
                    else ""
                )
                raise TypeError(
                    f"{agent}_callback= takes SB3 callbacks (a BaseCallback or a list of them), "
                    f"got {type(callback).__name__}{hint}"
                )


def _path_mover(saved_in: str | None, root: Path) -> Callable[[Any], Any]:
    """Map a saved path under the folder that held the checkpoint folder (``saved_in``'s parent) to
    the same place under the folder that holds ``root`` now; other values pass unchanged."""
    if saved_in is None:  # saved before the record
        return lambda value: value
    old, new = Path(saved_in).parent, root.resolve().parent

    def move(value: Any) -> Any:
        if not (isinstance(value, str) and old != new and Path(value).is_absolute()):
            return value
        resolved = Path(value).resolve()  # as saved_in is (a symlinked /tmp, say)
        return str(new / resolved.relative_to(old)) if resolved.is_relative_to(old) else value

    return move


def latest_checkpoint(root: str | os.PathLike) -> tuple[Path, dict[str, Any]]:
    """The newest checkpoint folder in ``root`` (the one ``LATEST`` names) and its ``trainer.json``.

    :raises FileNotFoundError: without a ``LATEST`` in ``root``
    :raises ValueError: when the checkpoint's state cannot be read
    """
    root = Path(root)
    latest = root / LATEST
    if not latest.is_file():
        raise FileNotFoundError(f"no checkpoint in {root}: {latest} does not exist")
    folder = root / latest.read_text().strip()
    try:
        state = json.loads((folder / "trainer.json").read_text())
    except (OSError, ValueError) as error:
        raise ValueError(f"{folder} is not a readable checkpoint: {error}") from None
    return folder, state


def _json_scalar(value: object) -> object:
    """A numpy scalar (a method's settings may hold one) as the Python number it is; nothing else."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} {value!r} cannot be written to trainer.json")


def _rng_state() -> dict[str, Any]:
    """Global RNG states (python, numpy, torch) as JSON-serialisable values."""
    numpy_state = np.random.get_state(legacy=True)  # legacy=True is numpy's default (its stub says False)
    assert isinstance(numpy_state, tuple)  # what the legacy global RandomState (an MT19937) gives
    name, keys, position, has_gauss, cached = numpy_state
    version, internal, gauss = random.getstate()
    return {
        "python": [version, list(internal), gauss],
        "numpy": [name, keys.tolist(), position, has_gauss, cached],
        "torch": th.get_rng_state().tolist(),
    }


def _set_rng_state(state: dict[str, Any]) -> None:
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))
    name, keys, position, has_gauss, cached = state["numpy"]
    np.random.set_state((name, np.array(keys, dtype=np.uint32), position, has_gauss, cached))
    th.set_rng_state(th.tensor(state["torch"], dtype=th.uint8))


class AdversarialTrainer:
    """Alternating training of a protagonist and an adversary, both SB3 off-policy models.

    Build each model on its own view of the same task, then hand both to the trainer::

        protagonist = UACERSAC("MlpPolicy", ProtagonistView("Pendulum"))
        adversary = UACERSAC("MlpPolicy", AdversaryView("Pendulum"))
        AdversarialTrainer(protagonist, adversary, method="rarl", n_iterations=200).learn()

    Both models follow one schedule: before each phase of iteration n (1-based) the trainer sets
    the model's training progress to n / N, so UACERSAC's beta(n), learning-rate schedules and
    SB3's progress follow the iterations instead of restarting in every short ``learn()`` call.

    :param protagonist: the model that learns the task (on a ``ProtagonistView``)
    :param adversary: the model that pushes (on an ``AdversaryView``); ``None`` for methods without
        a learned adversary (``"sac"``)
    :param method: a name of ``sb3_uacer.adversarial.methods.METHODS`` or an ``AdversarialMethod``
    :param method_kwargs: keyword arguments of the named method
    :param n_iterations: N, the number of alternating iterations (paper 200)
    :param episodes_per_agent: episodes each agent learns for per iteration (paper 5)
    :param adversary_first: the adversary's phase comes first in an iteration, as in the paper
    :param protagonist_callback: SB3 callback(s) passed to every ``learn()`` of the protagonist;
        created once and reused, so their counters keep counting across phases
    :param adversary_callback: the same for the adversary
    :param callbacks: iteration-level callbacks (``IterationCallback`` or any object with
        ``on_iteration_end(trainer, iteration) -> bool``) for evaluation, checkpoints, early stop;
        those with ``resume_kwargs()`` are rebuilt by ``load``
    :param deterministic_opponent: whether the frozen agent acts deterministically
    :param log_folder: one logger per model for the whole run, in ``log_folder/<agent>/``. A model's
        own ``tensorboard_log`` adds TensorBoard files in ``tensorboard_log/<agent>_<n>/`` (SB3's
        layout) and its ``verbose >= 1`` the table on stdout, as SB3 would do for it
    :param log_formats: SB3 logger formats when ``log_folder`` is given; default csv, and tensorboard
        where it is installed (an optional dependency, as in SB3)
    :param seed: seeds the env resets of every phase (with the iteration and the agent); with models
        built with their own ``seed=`` (their initial weights, and the global RNGs that their action
        sampling draws from) it makes runs, and resumed runs, reproducible on the CPU (a model
        without one is warned about); ``None``: unseeded resets
    :param progress_bar: one progress bar over the iterations
    :param verbose: 1 prints a line per iteration (and, without ``log_folder``, the models' tables)
    """

    def __init__(
        self,
        protagonist: OffPolicyAlgorithm,
        adversary: OffPolicyAlgorithm | None = None,
        method: str | AdversarialMethod = "rarl",
        method_kwargs: dict[str, Any] | None = None,
        n_iterations: int = 200,
        episodes_per_agent: int = 5,
        adversary_first: bool = True,
        protagonist_callback: BaseCallback | list[BaseCallback] | None = None,
        adversary_callback: BaseCallback | list[BaseCallback] | None = None,
        callbacks: Sequence[IterationCallback] | None = (),
        deterministic_opponent: bool = False,
        log_folder: str | os.PathLike | None = None,
        log_formats: str | Sequence[str] = DEFAULT_LOG_FORMATS,
        seed: int | None = None,
        progress_bar: bool = False,
        verbose: int = 0,
        _log_suffix: str = "",
    ) -> None:
        n_iterations = check_count("n_iterations", n_iterations)  # a numpy int would break trainer.json
        episodes_per_agent = check_count("episodes_per_agent", episodes_per_agent)
        adversary_first = check_bool("adversary_first", adversary_first)
        deterministic_opponent = check_bool("deterministic_opponent", deterministic_opponent)
        if seed is not None:
            seed = check_count("seed", seed, minimum=0)
        self.method = make_method(method, **check_kwargs("method_kwargs", method_kwargs))
        if callbacks is None:
            callbacks = ()
        if callable(getattr(callbacks, "on_iteration_end", None)):  # one callback, not in a list
            callbacks = [callbacks]  # type: ignore[list-item]
        if isinstance(log_formats, str):  # "csv" would be read as the formats "c", "s", "v"
            log_formats = (log_formats,)
        _check_callbacks(callbacks, protagonist_callback, adversary_callback)
        self.protagonist = protagonist
        self.adversary = adversary
        self.n_iterations = n_iterations
        self.episodes_per_agent = episodes_per_agent
        self.adversary_first = adversary_first
        self.callbacks = list(callbacks)
        self.deterministic_opponent = deterministic_opponent
        self.log_folder = None if log_folder is None else Path(log_folder)
        self.log_formats = tuple(log_formats)
        self.seed = seed
        self.progress_bar = progress_bar
        self.verbose = verbose
        self.iteration = 0
        """Number of completed iterations."""
        self.history: list[dict[str, Any]] = []
        """Per iteration: mean episode return of each phase and wall-clock seconds."""
        self._replay_checkpointer = ReplayCheckpointer(LATEST)
        self._checkpoint_folders: set[Path] = set()
        """Checkpoint folders of this run: loaded from, or saved into."""
        self._agent_callbacks = {"protagonist": protagonist_callback, "adversary": adversary_callback}
        self._closed = False
        self._check_models()
        if seed is not None:
            unseeded = [agent for agent, model in self.models.items() if model.seed is None]
            if unseeded:
                warnings.warn(
                    f"the {' and the '.join(unseeded)} {'was' if len(unseeded) == 1 else 'were'} built "
                    "without seed=, so the trainer's seed alone does not make the run reproducible "
                    "(initial weights, sampled actions): build each model with a seed of its own",
                    stacklevel=2,
                )
        self._wire_opponents()
        self._set_loggers(_log_suffix)

    @property
    def models(self) -> dict[AgentName, OffPolicyAlgorithm]:
        """The trained agents by name: ``protagonist``, and ``adversary`` where the method has one."""
        models: dict[AgentName, OffPolicyAlgorithm] = {"protagonist": self.protagonist}
        if self.adversary is not None:
            models["adversary"] = self.adversary
        return models

    def _check_models(self) -> None:
        for agent, model in (("protagonist", self.protagonist), ("adversary", self.adversary)):
            if model is not None and not isinstance(model, OffPolicyAlgorithm):
                raise TypeError(
                    f"the {agent} must be an SB3 off-policy model (SAC, TD3, TQC, UACERSAC, ...), "
                    f"got {type(model).__name__}"
                )
        if self.method.needs_adversary and self.adversary is None:
            raise ValueError(f"method {self.method.name!r} trains an adversary: pass adversary=<SB3 model>")
        if not self.method.needs_adversary and self.adversary is not None:
            raise ValueError(f"method {self.method.name!r} trains no adversary: pass adversary=None")
        self.protagonist_view = _view_of(self.protagonist, ProtagonistView, "protagonist")
        self.adversary_view = None
        if self.adversary is None:
            return
        self.adversary_view = _view_of(self.adversary, AdversaryView, "adversary")
        pro_env, adv_env = self.protagonist_view.shared_env, self.adversary_view.shared_env
        if pro_env.task_name != adv_env.task_name:
            raise ValueError(
                f"protagonist and adversary learn on different tasks: {pro_env.task_name!r} vs {adv_env.task_name!r}"
            )
        if self.adversary.observation_space != self.protagonist.observation_space:
            raise ValueError(
                f"observation spaces differ: protagonist {self.protagonist.observation_space}, "
                f"adversary {self.adversary.observation_space}"
            )
        if self.protagonist.action_space != adv_env.protagonist_action_space:
            raise ValueError(
                f"the protagonist's action space {self.protagonist.action_space} is not the one the adversary's "
                f"view expects, {adv_env.protagonist_action_space}"
            )
        if self.adversary.action_space != pro_env.adversary_action_space:
            bodies = [getattr(env, "bodies", None) for env in (adv_env, pro_env)]
            pushed = f" (it pushes {bodies[0]}, the protagonist's view {bodies[1]})" if all(bodies) else ""
            raise ValueError(
                f"the adversary's action space {self.adversary.action_space} is not the one the protagonist's "
                f"view expects, {pro_env.adversary_action_space}{pushed}"
            )
        for name, (mine, theirs) in _task_settings(pro_env, adv_env).items():
            if mine != theirs:
                raise ValueError(
                    f"protagonist and adversary learn on {pro_env.task_name} set up differently: {name} "
                    f"{mine!r} vs {theirs!r}; make both views with the same settings"
                )

    def _wire_opponents(self) -> None:
        deterministic = self.deterministic_opponent
        self.protagonist_view.set_opponent(self.adversary, deterministic=deterministic)
        if self.adversary_view is not None:
            self.adversary_view.set_opponent(self.protagonist, deterministic=deterministic)

    def _set_loggers(self, log_suffix: str) -> None:
        """One logger per model for the whole run (SB3 would otherwise make one per ``learn()``),
        which honours the model's own ``tensorboard_log`` and ``verbose``."""
        for agent, model in self.models.items():
            folder, outputs = None, []
            if self.log_folder is not None:
                folder = str(self.log_folder / agent)
                outputs = [make_output_format(f, folder, log_suffix) for f in self.log_formats]
            if model.tensorboard_log is not None:
                run = get_latest_run_id(model.tensorboard_log, agent) + 1
                tensorboard_folder = os.path.join(model.tensorboard_log, f"{agent}_{run}")
                outputs.append(make_output_format("tensorboard", tensorboard_folder))
                folder = folder or tensorboard_folder
            if model.verbose >= 1 or (self.log_folder is None and self.verbose):
                outputs.append(HumanOutputFormat(sys.stdout))
            model.set_logger(Logger(folder=folder, output_formats=outputs))

    def _phase_seed(self, iteration: int, agent: AgentName) -> int | None:
        if self.seed is None:
            return None
        entropy = [self.seed, iteration, 0 if agent == "protagonist" else 1]
        return int(np.random.SeedSequence(entropy).generate_state(1)[0])

    def _run_phase(self, phase: Phase, iteration: int) -> tuple[PhaseCallback, bool]:
        """Let ``phase.agent`` learn for ``phase.n_episodes`` episodes from a fresh (seeded) reset.

        The returned callback holds the learner's undiscounted episode returns and the protagonist's
        discounted ones (from the task reward, discounted with the protagonist's gamma); the flag
        says whether the method's or the agent's own callbacks asked to stop.
        """
        model = self.models[phase.agent]
        progress = iteration / self.n_iterations
        if hasattr(model, "set_training_progress"):  # UACERSAC; PhaseCallback pins it for any model
            model.set_training_progress(progress)
        env = model.get_env()
        assert env is not None  # _check_models checked that it is a DummyVecEnv
        seed = self._phase_seed(iteration, phase.agent)
        if seed is not None:
            env.seed(seed)
        model._last_obs = env.reset()  # type: ignore[assignment]  # as in SB3's _setup_learn: its VecEnvObs is wider
        model._last_episode_starts = np.ones((env.num_envs,), dtype=bool)
        phase_callback = PhaseCallback(phase.n_episodes, progress, task_gamma=self.protagonist.gamma)
        user_callback = self._agent_callbacks[phase.agent]
        callbacks = self.method.callbacks(self, phase, iteration)
        if isinstance(user_callback, list):
            callbacks += user_callback
        elif user_callback is not None:
            callbacks.append(user_callback)
        horizon = getattr(self.protagonist_view.shared_env, "horizon", None) or 10**9
        others = StopRecorder(callbacks)
        model.learn(
            total_timesteps=phase.n_episodes * horizon + 1,
            callback=CallbackList([others, phase_callback]),
            log_interval=None,  # type: ignore[arg-type]  # SB3 annotates int, but its collect_rollouts takes None: no log dumps
            reset_num_timesteps=False,
            tb_log_name=phase.agent,
        )
        return phase_callback, others.stopped

    def _record(
        self, model: OffPolicyAlgorithm, iteration: int, returns: list[float], seconds: float
    ) -> None:
        model.logger.record("iteration/n", iteration)
        model.logger.record("iteration/phase_return", float(np.mean(returns)) if returns else float("nan"))
        model.logger.record("iteration/phase_seconds", seconds)
        beta = getattr(model, "beta", None)
        if beta is not None:
            model.logger.record("iteration/beta", beta)
        model.dump_logs()

    def train(self) -> tuple[OffPolicyAlgorithm, OffPolicyAlgorithm | None]:
        """Run the remaining iterations; returns ``(protagonist, adversary)``."""
        if self._closed:
            raise RuntimeError("this trainer is closed (its log files with it): load its checkpoint to go on")
        if self.iteration >= self.n_iterations:
            warnings.warn(
                f"all {self.n_iterations} iterations are done, so learn() trains nothing: raise "
                "trainer.n_iterations to go on (AdversarialTrainer.load(..., n_iterations=...) for a checkpoint)",
                stacklevel=2,
            )
        self.method.setup(self)
        for callback in self.callbacks:
            if hasattr(callback, "on_trainer_start"):
                callback.on_trainer_start(self)
        bar = tqdm(
            total=self.n_iterations, initial=self.iteration, disable=not self.progress_bar, unit="iteration"
        )
        try:
            while self.iteration < self.n_iterations:
                if not self._train_iteration(self.iteration + 1):
                    break
                bar.update(1)
        finally:
            bar.close()
        for callback in self.callbacks:
            if hasattr(callback, "on_trainer_end"):
                callback.on_trainer_end(self)
        return self.protagonist, self.adversary

    learn = train

    def close(self) -> None:
        """Close the log files of the loggers this trainer gave the models (csv, TensorBoard).

        The models stay usable: a later ``learn()`` of one alone makes its own logger, as SB3 does
        for a model without one. Closing twice does nothing; ``with AdversarialTrainer(...) as
        trainer:`` closes on leaving the block.
        """
        if self._closed:
            return
        for model in self.models.values():
            model.logger.close()
            model._custom_logger = False  # SB3's flag of set_logger(): learn() configures a new logger
        self._closed = True

    def __enter__(self) -> AdversarialTrainer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _train_iteration(self, iteration: int) -> bool:
        """One iteration; ``False`` when a callback asked to stop."""
        start = time.perf_counter()
        record: dict[str, Any] = {"iteration": iteration}
        phases = self.method.phases(self, iteration)
        stopped = False
        for index, phase in enumerate(phases):
            self.method.on_phase_start(self, phase, iteration)
            phase_start = time.perf_counter()
            result, stopped = self._run_phase(phase, iteration)
            returns = result.episode_returns
            seconds = time.perf_counter() - phase_start
            self.method.on_phase_end(self, phase, iteration, returns, result.discounted_returns)
            self._record(self.models[phase.agent], iteration, returns, seconds)
            record[f"{phase.agent}_return"] = float(np.mean(returns)) if returns else float("nan")
            if not result.completed or (stopped and index < len(phases) - 1):
                warnings.warn(
                    f"an SB3 callback of the {phase.agent} stopped training in iteration {iteration}, "
                    f"before its end: the trainer's iteration stays {self.iteration}, the last completed "
                    "one (a checkpoint's), while the models in memory trained on",
                    stacklevel=3,
                )
                return False
        self.iteration = iteration
        record["seconds"] = time.perf_counter() - start
        self.history.append(record)
        if self.verbose:
            print(", ".join(f"{key} {value:.4g}" for key, value in record.items()))
        keep_going = not stopped  # an agent's callback stopped at the iteration's very end
        for callback in self.callbacks:
            keep_going = callback.on_iteration_end(self, iteration) is not False and keep_going
        return keep_going

    def save(self, path: str | os.PathLike, save_replay_buffers: bool = True) -> Path:
        """Write a resumable checkpoint into the folder ``path``; returns the checkpoint's folder.

        The checkpoint is written to a temporary folder, synced to disk and published by atomically
        replacing the ``LATEST`` pointer, so a kill (or a crash of the machine) at any moment leaves
        the previous checkpoint loadable.
        Older checkpoints are removed once the new one is published. The replay buffers are
        written incrementally (the transitions added since the previous checkpoint in ``path``, see
        ``sb3_uacer.common.replay_checkpoint``) into ``path/replay/``, shared by the checkpoints.
        """
        root = Path(path)
        self.check_checkpoint_folder(root)
        root.mkdir(parents=True, exist_ok=True)
        for stale in root.glob(".checkpoint-*"):  # left by a save that was killed
            shutil.rmtree(stale, ignore_errors=True)
        name = f"checkpoint-{self.iteration:06d}"
        staging = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
        final = root / staging.name.removeprefix(".")  # unique: never replaces a published checkpoint
        try:
            share_like_open(staging)
            self._write_checkpoint(staging, save_replay_buffers)
            publish(staging, final)  # on disk before LATEST names it, and before the old one goes
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
        write_atomic(root / LATEST, final.name)
        for old in root.glob("checkpoint-*"):
            if old != final:
                shutil.rmtree(old, ignore_errors=True)
        self._replay_checkpointer.published(final)
        self._checkpoint_folders.add(root.resolve())
        return final

    def check_checkpoint_folder(self, path: str | os.PathLike) -> None:
        """Refuse a folder that holds another run's checkpoint, which ``save`` would replace.

        A folder is this run's when the trainer was loaded from it or has saved into it.
        """
        root = Path(path)
        latest = root / LATEST
        if latest.is_file() and root.resolve() not in self._checkpoint_folders:
            raise FileExistsError(
                f"{root} holds the checkpoint {latest.read_text().strip()} of another run, which saving "
                f"would replace: resume that run with AdversarialTrainer.load({str(root)!r}), or save into "
                "another folder"
            )

    def _write_checkpoint(self, folder: Path, save_replay_buffers: bool) -> None:
        for agent, model in self.models.items():
            model.save(folder / f"{agent}.zip")
            if save_replay_buffers:
                assert model.replay_buffer is not None  # a set-up model (it has an env) has its buffer
                self._replay_checkpointer.write(agent, model.replay_buffer, model.num_timesteps, folder)
        resumable = [(callback, getattr(callback, "resume_kwargs", None)) for callback in self.callbacks]
        state = {
            "checkpoint_format": CHECKPOINT_FORMAT,
            "iteration": self.iteration,
            "n_iterations": self.n_iterations,
            "episodes_per_agent": self.episodes_per_agent,
            "adversary_first": self.adversary_first,
            "deterministic_opponent": self.deterministic_opponent,
            "seed": self.seed,
            "task": {
                name: mine for name, (mine,) in _task_settings(self.protagonist_view.shared_env).items()
            },
            "method": class_path(self.method),
            "method_state": self.method.state_dict(),
            "models": {agent: class_path(model) for agent, model in self.models.items()},
            "replay_buffers": save_replay_buffers,
            "history": self.history,
            "rng": _rng_state(),
            "saved_in": str(folder.parent.resolve()),  # load() moves the paths below its folder with it
            "options": {  # what load() needs to go on logging and checkpointing as this run does
                "log_folder": None if self.log_folder is None else str(self.log_folder),
                "log_formats": list(self.log_formats),
                "progress_bar": self.progress_bar,
                "verbose": self.verbose,
            },
            "callbacks": [
                {"class": class_path(callback), "kwargs": resume_kwargs()}
                for callback, resume_kwargs in resumable
                if callable(resume_kwargs)
            ],
            "other_callbacks": [
                type(callback).__name__
                for callback, resume_kwargs in resumable
                if not callable(resume_kwargs)
            ],
        }
        (folder / "trainer.json").write_text(json.dumps(state, default=_json_scalar))

    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        env: EnvSpec | None = None,
        protagonist_env: gym.Env | None = None,
        adversary_env: gym.Env | None = None,
        device: th.device | str = "auto",
        **kwargs: Any,
    ) -> AdversarialTrainer:
        """Resume from the newest checkpoint in ``path``.

        :param env: the task (a name or id of ``sb3_uacer.envs.TASKS``, or a factory of shared envs)
            from which the two views are made; or pass the views as ``protagonist_env`` and
            ``adversary_env``
        :param kwargs: trainer arguments over the saved ones: ``log_folder``, ``log_formats``,
            ``progress_bar`` and ``verbose`` are the run's unless given, and so are its iteration
            callbacks that have ``resume_kwargs()`` (``CheckpointEveryIterations``) unless
            ``callbacks`` is given; the others (e.g. ``RobustnessEvalCallback``) must be passed again.
            Saved paths inside the folder that held ``path`` follow it when it was moved or copied
            (a run moved from scratch to project storage logs and checkpoints where it now is).

        The models' zip files hold pickles (SB3's format), as do the replay buffers of format-1
        checkpoints: load only checkpoints you trust.
        """
        root = Path(path)
        folder, state = latest_checkpoint(root)
        own = {
            key: state[key]
            for key in ("episodes_per_agent", "adversary_first", "deterministic_opponent", "seed")
        }
        clash = sorted(own.keys() & kwargs.keys())
        if clash:
            raise ValueError(
                f"{clash[0]} is the run's own setting ({own[clash[0]]!r} in {folder}): a resumed run keeps "
                f"it; load without {clash[0]}= (n_iterations may change)"
            )
        version = state.get("checkpoint_format", 1)
        if version not in (1, CHECKPOINT_FORMAT):
            raise ValueError(
                f"{folder} is a checkpoint of format {version!r}; this sb3_uacer reads formats 1 and "
                f"{CHECKPOINT_FORMAT}: load it with the sb3_uacer version that wrote it"
            )
        replay_checkpointer = ReplayCheckpointer(LATEST)
        if env is not None:
            protagonist_env = protagonist_env or ProtagonistView(env)
            adversary_env = adversary_env or AdversaryView(env)
        if protagonist_env is None:
            raise ValueError("pass env=<task> or protagonist_env=<ProtagonistView> to load a trainer")
        view = protagonist_env.unwrapped  # not a view: the trainer refuses it, naming what it got
        if isinstance(view, ProtagonistView):  # checkpoints from before the record have no "task"
            _check_saved_task(folder, state.get("task", {}), view.shared_env)
        models: dict[str, OffPolicyAlgorithm] = {}
        for agent, saved_class in state["models"].items():
            agent_env = protagonist_env if agent == "protagonist" else adversary_env
            if agent_env is None:
                raise ValueError(
                    "the checkpoint has an adversary: pass env=<task> or adversary_env=<AdversaryView>"
                )
            model_class: type[OffPolicyAlgorithm] = import_class(saved_class)
            with warnings.catch_warnings():  # a run goes on in the precision it ran in, or not at all
                warnings.simplefilter("error", PrecisionFallbackWarning)
                try:
                    model = model_class.load(folder / f"{agent}.zip", env=agent_env, device=device)
                except PrecisionFallbackWarning as fallback:
                    raise ValueError(
                        f"{folder}: the {agent} trained in bf16, and a resumed run keeps its precision, but "
                        f"{fallback.reason}: resume it where bf16 runs natively"
                    ) from None
            if state["replay_buffers"] and version == 1:
                model.load_replay_buffer(folder / f"{agent}_replay_buffer.pkl")
            elif state["replay_buffers"]:
                assert model.replay_buffer is not None  # load() sets the model up, buffer included
                replay_checkpointer.restore(agent, model.replay_buffer, folder)
            models[agent] = model
        method = import_class(state["method"])()
        method.load_state_dict(state["method_state"])
        moved = _path_mover(state.get("saved_in"), root)
        kwargs = {**{key: moved(value) for key, value in state.get("options", {}).items()}, **kwargs}
        if "callbacks" not in kwargs:
            kwargs["callbacks"] = [
                import_class(saved["class"])(**{key: moved(value) for key, value in saved["kwargs"].items()})
                for saved in state.get("callbacks", [])
            ]
            if state.get("other_callbacks"):
                warnings.warn(
                    f"{folder}: the run's callbacks {', '.join(state['other_callbacks'])} cannot be rebuilt "
                    "(they have no resume_kwargs()): pass callbacks=[...] to load() to keep them",
                    stacklevel=2,
                )
        else:
            given = {class_path(callback) for callback in kwargs["callbacks"] or ()}
            dropped = [saved["class"] for saved in state.get("callbacks", []) if saved["class"] not in given]
            if dropped:
                warnings.warn(
                    f"{folder}: the run had {', '.join(name.rpartition(':')[2] for name in dropped)}, which "
                    "the callbacks given to load() replace: add it to them to keep checkpointing",
                    stacklevel=2,
                )
        kwargs.setdefault("n_iterations", state["n_iterations"])
        trainer = cls(
            models["protagonist"],
            models.get("adversary"),
            method=method,
            _log_suffix=f"_resumed_{state['iteration']}",
            **own,
            **kwargs,
        )
        trainer.iteration = state["iteration"]
        trainer.history = state["history"]
        trainer._replay_checkpointer = replay_checkpointer
        trainer._checkpoint_folders.add(root.resolve())
        _set_rng_state(state["rng"])
        return trainer
