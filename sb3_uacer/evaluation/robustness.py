"""Robustness evaluation: the protagonist's return over a grid of physics parameters with the adversary off.

This is QARL's protocol, which the UACER paper follows: sweep two physical parameters on a grid, run
the policy at each point with no adversary, and call the mean over the whole grid the robustness
number. :class:`RobustnessEvalCallback` does this during training (as an SB3 callback or as an
iteration callback of the adversarial trainer) and appends every evaluation to a
:class:`RobustnessRecord` on disk, which :func:`load_robustness_record` reads back.
"""

from __future__ import annotations

import contextlib
import copy
import io
import os
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, EventCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import check_for_correct_spaces
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_uacer.common.checks import check_bool, check_count
from sb3_uacer.common.files import write_atomic
from sb3_uacer.common.registry import check_choice
from sb3_uacer.common.seeding import forked_torch_rng
from sb3_uacer.common.vec_normalize import normalized_observation
from sb3_uacer.envs import ProtagonistView, RobustnessGrid, perturb, robustness_grid
from sb3_uacer.envs.perturbation import check_protocol

Model = BaseAlgorithm | BasePolicy
_RECORD_VERSION = 1


EPISODE_SEEDS = ("fixed", "per_sweep")
"""How a run's sweeps seed their episodes: the same base seed for every sweep, or one per sweep."""
_SWEEP_STREAM = 2


def episode_seed(seed: int, point: int, episode: int, n_eval_episodes: int) -> int:
    """The seed of ``episode`` at grid ``point`` (its row-major index): env reset and torch both get it.

    With ``episode_seeds="fixed"`` every sweep reuses the same seeds, so successive evaluations differ
    only through the policy (common random numbers make the robustness curve less noisy), and any point
    can be re-run on its own.
    """
    return seed + point * n_eval_episodes + episode


def sweep_seed(seed: int, episode_seeds: str, when: int) -> int:
    """The base seed of the sweep made at iteration (or timestep) ``when``: ``seed`` itself when
    ``"fixed"``, else one drawn from ``(seed, when)``, so each sweep's episodes are independent of the
    others' (as the QARL code's unseeded evaluations) and a resumed run repeats its own."""
    if check_choice("episode_seeds", episode_seeds, EPISODE_SEEDS) == "fixed":
        return seed
    # The third word keeps these apart from the training phases' resets ([seed, iteration, 0 or 1],
    # AdversarialTrainer._phase_seed); 31 bits leave room for the episodes' offsets below 2**32.
    return int(np.random.SeedSequence([seed, when, _SWEEP_STREAM]).generate_state(1)[0] >> 1)


def _check_spaces(env: gym.Env, model: Model) -> None:
    try:
        check_for_correct_spaces(env, model.observation_space, model.action_space)
    except ValueError as error:
        raise ValueError(
            f"the robustness eval env does not match the protagonist (first the model's space, then the eval "
            f"env's): {error}. Wrap the eval env the way the protagonist's training env is wrapped, with "
            "Gymnasium wrappers (e.g. QARL's appended temperature, set to 0); of SB3's VecEnv wrappers only "
            "VecNormalize is applied (its statistics, from the model), others such as VecFrameStack are not"
        ) from error


def _stack(observations: list[Any]) -> Any:
    """A batch of observations as SB3's ``predict`` takes it (dict observations key by key)."""
    if isinstance(observations[0], dict):
        return {key: np.stack([observation[key] for observation in observations]) for key in observations[0]}
    return np.stack(observations)


def _lockstep_returns(
    model: Model, envs: Sequence[gym.Env], seeds: list[int], deterministic: bool
) -> list[float]:
    """Undiscounted returns of one episode per env (``reset(seed=seeds[i])``), stepped together.

    One ``predict`` per step acts for every env whose episode is still running, as SB3's
    ``evaluate_policy`` does on a VecEnv; with one env, a batch of one (the same as ``predict`` of the
    single observation, which SB3 makes a batch of one).
    """
    observations = [env.reset(seed=seed)[0] for env, seed in zip(envs, seeds, strict=True)]
    totals = [0.0] * len(envs)
    running = list(range(len(envs)))
    while running:
        batch = normalized_observation(model, _stack([observations[i] for i in running]))
        actions, _ = model.predict(batch, deterministic=deterministic)
        still_running = []
        for i, action in zip(running, actions, strict=True):
            observations[i], reward, terminated, truncated, _ = envs[i].step(action)
            totals[i] += float(reward)
            if not (terminated or truncated):
                still_running.append(i)
        running = still_running
    return totals


NO_ADVERSARY = "the robustness eval env must have no adversary (a ProtagonistView without opponent)"


def evaluate_robustness(
    model: Model,
    env: gym.Env | Sequence[gym.Env],
    grid: RobustnessGrid | str | None = None,
    n_eval_episodes: int = 1,
    deterministic: bool = False,
    seed: int = 0,
    protocol: str = "physical",
) -> np.ndarray:
    """Undiscounted returns of ``model`` on ``env`` per point of ``grid``: shape (rows, columns, episodes).

    One env is perturbed in place point after point (:func:`~sb3_uacer.envs.perturb` restores the
    nominal physics after each point, also when an episode raises). Episode ``e`` at row-major point
    ``p`` is seeded with :func:`episode_seed`, in the env's reset and in torch (for a stochastic policy)
    inside a forked torch RNG. ``model.predict`` acts, so an algorithm whose ``predict`` acts differently
    in evaluation (e.g. SAC MixedNE-LD with delta = 0) is evaluated that way; a model trained under
    SB3's ``VecNormalize`` acts on observations normalised with its statistics (read, not updated).

    Given several copies of the env, the episodes (in the order above) run ``len(env)`` at a time in
    lockstep, each copy perturbed to its own episode's point, with one batched ``predict`` per step:
    several times faster, since a small network's ``predict`` costs more than the physics step. Each
    episode's env reset keeps its seed; torch is seeded once per batch of episodes (with the seed of
    its first), so a stochastic policy's noise and the batched matmuls' rounding differ from the
    one-env sweep, not its distribution. Results depend on the number of copies, which a record keeps.

    :param env: the protagonist's task with no adversary (e.g. ``ProtagonistView(task)``), with the
        protagonist's observation and action spaces, or a sequence of copies of it (e.g. ``copy.deepcopy``).
    :param grid: a :class:`~sb3_uacer.envs.RobustnessGrid`, a task name for its
        :func:`~sb3_uacer.envs.robustness_grid`, or None for the grid of the env's task
    :param protocol: how each point is written (:func:`~sb3_uacer.envs.perturb`): ``"physical"``
        (MuJoCo's derived constants recomputed) or ``"reference"`` (the entries alone, as the papers' code)
    """
    check_protocol(protocol)
    n_eval_episodes = check_count("n_eval_episodes", n_eval_episodes)
    deterministic = check_bool("deterministic", deterministic)
    seed = check_count("seed", seed, minimum=0)
    if isinstance(env, VecEnv):
        raise TypeError(
            f"env must be a Gymnasium env (e.g. ProtagonistView(task)) or a sequence of copies of it, got a "
            f"{type(env).__name__}: the sweep perturbs and steps each env itself (a model's VecNormalize "
            "statistics are applied from the model)"
        )
    envs = [env] if isinstance(env, gym.Env) else list(env)
    if not envs:
        raise ValueError("evaluate_robustness needs at least one env, got an empty sequence")
    for each in envs:
        if not isinstance(each, gym.Env):
            raise TypeError(f"env must be a Gymnasium env or a sequence of them, got a {type(each).__name__}")
        _check_spaces(each, model)
        if getattr(each.unwrapped, "has_opponent", False):
            raise ValueError(NO_ADVERSARY)
    if not isinstance(grid, RobustnessGrid):
        task_name = getattr(getattr(envs[0].unwrapped, "shared_env", None), "task_name", None)
        if grid is None and task_name is None:
            raise ValueError(
                "grid=None takes the env's task's grid, but the env is not a task's view: pass a grid"
            )
        grid = _resolve_grid(grid, task_name or "")
    episodes = [
        (values, episode_seed(seed, point, episode, n_eval_episodes))
        for point, (_, values) in enumerate(grid.points())
        for episode in range(n_eval_episodes)
    ]
    returns = np.empty(len(episodes), dtype=np.float64)
    with forked_torch_rng(model.device):
        for start in range(0, len(episodes), len(envs)):
            batch = episodes[start : start + len(envs)]
            batch_envs, seeds = envs[: len(batch)], [seed_here for _, seed_here in batch]
            torch.manual_seed(seeds[0])
            with contextlib.ExitStack() as perturbed:
                for each, (values, _) in zip(batch_envs, batch, strict=True):
                    perturbed.enter_context(perturb(each, values, protocol=protocol))
                returns[start : start + len(batch)] = _lockstep_returns(
                    model, batch_envs, seeds, deterministic
                )
    return returns.reshape(*grid.shape, n_eval_episodes)


@dataclass(frozen=True)
class RobustnessRecord:
    """Every robustness evaluation of one run (one entry per evaluation along axis 0) and its protocol.

    :param iterations: the trainer's completed iteration count at each evaluation, -1 for an evaluation
        of a plain SB3 run (no iterations).
    :param timesteps: the protagonist's ``num_timesteps`` at each evaluation.
    :param robustness: the grid mean of each evaluation (the robustness number).
    :param returns: every episode's return, shape (evaluations, rows, columns, episodes).
    :param sweep_seconds: the wall-clock time of each sweep.
    :param protocol: the perturbation protocol (``"physical"`` or ``"reference"``); records written
        before it existed are ``"physical"``.
    :param n_envs: how many episodes each sweep ran in lockstep (:func:`evaluate_robustness`); records
        written before it existed ran one.
    :param episode_seeds: how the sweeps were seeded (:func:`sweep_seed`); records written before it
        existed are ``"fixed"``.
    """

    grid: RobustnessGrid
    n_eval_episodes: int
    deterministic: bool
    seed: int
    iterations: np.ndarray
    timesteps: np.ndarray
    robustness: np.ndarray
    returns: np.ndarray
    sweep_seconds: np.ndarray
    protocol: str = "physical"
    n_envs: int = 1
    episode_seeds: str = "fixed"

    @classmethod
    def empty(
        cls,
        grid: RobustnessGrid,
        n_eval_episodes: int,
        deterministic: bool,
        seed: int,
        protocol: str = "physical",
        n_envs: int = 1,
        episode_seeds: str = "fixed",
    ) -> RobustnessRecord:
        return cls(
            grid,
            n_eval_episodes,
            deterministic,
            seed,
            iterations=np.empty(0, dtype=np.int64),
            timesteps=np.empty(0, dtype=np.int64),
            robustness=np.empty(0, dtype=np.float64),
            returns=np.empty((0, *grid.shape, n_eval_episodes), dtype=np.float64),
            sweep_seconds=np.empty(0, dtype=np.float64),
            protocol=protocol,
            n_envs=n_envs,
            episode_seeds=episode_seeds,
        )

    def __len__(self) -> int:
        return len(self.robustness)

    @property
    def grids(self) -> np.ndarray:
        """The mean return at each grid point, shape (evaluations, rows, columns): what heat maps show."""
        return self.returns.mean(axis=-1)

    def append(
        self, iteration: int | None, timesteps: int, returns: np.ndarray, sweep_seconds: float
    ) -> RobustnessRecord:
        """A new record with one more evaluation (``returns`` of shape (rows, columns, episodes))."""
        expected = (*self.grid.shape, self.n_eval_episodes)
        if returns.shape != expected:
            raise ValueError(f"returns must have shape {expected}, got {returns.shape}")
        return replace(
            self,
            iterations=np.append(self.iterations, -1 if iteration is None else iteration),
            timesteps=np.append(self.timesteps, timesteps),
            robustness=np.append(self.robustness, returns.mean()),
            returns=np.concatenate([self.returns, returns[None]]),
            sweep_seconds=np.append(self.sweep_seconds, sweep_seconds),
        )

    def before_iteration(self, iteration: int) -> RobustnessRecord:
        """The record without the evaluations of iteration ``iteration`` or later (-1 entries stay)."""
        return self._kept(self.iterations < iteration)

    def up_to_timestep(self, timesteps: int) -> RobustnessRecord:
        """The record without the evaluations made after ``timesteps``."""
        return self._kept(self.timesteps <= timesteps)

    def _kept(self, keep: np.ndarray) -> RobustnessRecord:
        return replace(
            self,
            iterations=self.iterations[keep],
            timesteps=self.timesteps[keep],
            robustness=self.robustness[keep],
            returns=self.returns[keep],
            sweep_seconds=self.sweep_seconds[keep],
        )

    def same_protocol(self, other: RobustnessRecord) -> bool:
        """Whether ``other`` sweeps the same grid the same way, so the two can share one record."""
        return self._protocol_fields() == other._protocol_fields()

    def _protocol_fields(self) -> tuple[Any, ...]:
        return (
            self.grid,
            self.n_eval_episodes,
            self.deterministic,
            self.seed,
            self.protocol,
            self.n_envs,
            self.episode_seeds,
        )

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the record as ``.npz`` atomically (:func:`~sb3_uacer.common.files.write_atomic`): a
        crash leaves the previous complete record, never a torn one."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        grid = self.grid
        buffer = io.BytesIO()  # ~1 KB per evaluation
        np.savez(
            buffer,
            version=_RECORD_VERSION,
            rows=grid.rows,
            row_values=np.array(grid.row_values),
            columns=grid.columns,
            column_values=np.array(grid.column_values),
            n_eval_episodes=self.n_eval_episodes,
            deterministic=self.deterministic,
            seed=self.seed,
            iterations=self.iterations,
            timesteps=self.timesteps,
            robustness=self.robustness,
            returns=self.returns,
            sweep_seconds=self.sweep_seconds,
            protocol=self.protocol,
            n_envs=self.n_envs,
            episode_seeds=self.episode_seeds,
        )
        write_atomic(path, buffer.getvalue())


def load_robustness_record(path: str | os.PathLike[str]) -> RobustnessRecord:
    """Read a record written by :meth:`RobustnessRecord.save` (e.g. by :class:`RobustnessEvalCallback`)."""
    not_a_record = f"{path} is not a robustness record (the .npz file RobustnessRecord.save writes)"
    try:
        loaded = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise
    except (OSError, ValueError, EOFError) as error:  # numpy's words for a file of another kind
        raise ValueError(f"{not_a_record}: {error}") from None
    if not isinstance(loaded, np.lib.npyio.NpzFile) or "version" not in loaded.files:
        raise ValueError(not_a_record)
    with loaded as data:
        if int(data["version"]) != _RECORD_VERSION:
            raise ValueError(
                f"{path}: record version {int(data['version'])}, this code reads {_RECORD_VERSION}"
            )
        grid = RobustnessGrid(
            str(data["rows"]),
            tuple(float(value) for value in data["row_values"]),
            str(data["columns"]),
            tuple(float(value) for value in data["column_values"]),
        )
        robustness, returns = data["robustness"], data["returns"]
        if (
            returns.ndim != 4
            or returns.shape[:1] != robustness.shape
            or not np.allclose(robustness, returns.mean(axis=(1, 2, 3)), rtol=1e-9, atol=1e-9, equal_nan=True)
        ):
            raise ValueError(f"{path}: its robustness numbers are not the means of its returns")
        return RobustnessRecord(
            grid,
            int(data["n_eval_episodes"]),
            bool(data["deterministic"]),
            int(data["seed"]),
            iterations=data["iterations"],
            timesteps=data["timesteps"],
            robustness=robustness,
            returns=returns,
            sweep_seconds=data["sweep_seconds"],
            protocol=str(data["protocol"]) if "protocol" in data else "physical",
            n_envs=int(data["n_envs"]) if "n_envs" in data else 1,
            episode_seeds=str(data["episode_seeds"]) if "episode_seeds" in data else "fixed",
        )


class IterationTrainer(Protocol):
    """What :class:`RobustnessEvalCallback` uses of the adversarial trainer."""

    protagonist: BaseAlgorithm
    n_iterations: int
    iteration: int


class RobustnessEvalCallback(EventCallback):
    """Evaluate robustness during training and keep every evaluation, in memory and on disk.

    Two ways to drive it:

    - as an SB3 callback of one model (``model.learn(..., callback=cb)``): every ``eval_freq`` calls,
      SB3's ``n_calls`` convention as in ``EvalCallback`` (with n envs, ``eval_freq`` calls are
      ``n * eval_freq`` steps);
    - as an iteration callback of the adversarial trainer, which calls ``on_trainer_start(trainer)``,
      ``on_iteration_end(trainer, iteration)`` after each completed iteration (counted from 1; False stops
      training) and ``on_trainer_end(trainer)``: every ``every_iterations`` iterations and after the last
      one (``trainer.n_iterations``, or the last completed one when training stopped early).

    Each evaluation logs the robustness number as ``eval/robustness`` to the model's logger, updates
    ``record`` (a :class:`RobustnessRecord`), ``last_grid``, ``last_mean_reward`` and ``best_mean_reward``
    (so SB3's ``StopTrainingOnNoModelImprovement`` works as ``callback_after_eval``), and rewrites the
    record file. A record file that already exists is continued (a resumed run), if it used the same
    protocol; a new run (an SB3 ``learn()`` from timestep 0, a trainer at iteration 0) is refused on a
    record with evaluations, which it would mix with its own. Evaluations made after the point a
    crashed run resumed from are dropped first, so each appears once: in trainer mode those of the
    iteration being evaluated or later, in SB3 mode those after the loaded model's ``num_timesteps``.

    :param eval_env: the protagonist's task with the adversary off: a
        :class:`~sb3_uacer.envs.ProtagonistView` without opponent, possibly wrapped (it needs the
        protagonist's observation space), or a task name (or its view's id), made into
        ``ProtagonistView(task)``. It is reused for every point and every evaluation, so it must not be
        the training env. A model trained under ``VecNormalize`` acts on observations normalised with
        its statistics (read, not updated).
    :param grid: the two parameters to sweep: a :class:`~sb3_uacer.envs.RobustnessGrid` of any physics
        parameter names the env knows, a task name for its :func:`~sb3_uacer.envs.robustness_grid`, or
        None for the grid of the eval env's task.
    :param n_eval_episodes: episodes per grid point (the paper: 1).
    :param eval_freq: SB3 mode: evaluate every ``eval_freq`` calls of the callback.
    :param every_iterations: trainer mode: evaluate every ``every_iterations`` iterations (the paper: 5).
    :param deterministic: act with the policy's mean action; QARL's evaluation acts stochastically.
    :param seed: base seed of the sweeps (see :func:`episode_seed`).
    :param protocol: how the grid's values are written: ``"physical"`` (MuJoCo's derived constants
        recomputed, the default) or ``"reference"`` (the entries alone, as the papers' code; see
        :func:`~sb3_uacer.envs.perturb`).
    :param n_envs: episodes run in lockstep with one batched ``predict`` per step (the eval env and
        ``n_envs - 1`` deep copies of it, made once; see :func:`evaluate_robustness`). 1 (the default)
        runs them one after another, as QARL's code; 11 (a grid row) makes a dm_control sweep 2.0-3.8x
        faster for 5-12 MB per copy (1 thread of the 2-core AMD EPYC, family 25 model 1, 2026-12-17;
        ``benchmarks/sweep_throughput.md``).
    :param record_path: the ``.npz`` file that keeps every evaluation; None keeps them in memory only.
    :param callback_after_eval: an SB3 callback to run after each evaluation; it can stop training.
    :param verbose: 1 prints each evaluation.
    :param episode_seeds: ``"fixed"`` (the default): every sweep seeds its episodes from ``seed``, so
        the curve compares the same episodes; ``"per_sweep"``: each sweep from ``(seed, iteration)``
        (the timestep count in SB3 mode), independent draws as in the QARL code's evaluations, which
        keeps evaluation noise in the training-stability metric (see :func:`sweep_seed`).
    """

    def __init__(
        self,
        eval_env: gym.Env | str,
        grid: RobustnessGrid | str | None = None,
        n_eval_episodes: int = 1,
        eval_freq: int = 10_000,
        every_iterations: int = 5,
        deterministic: bool = False,
        seed: int = 0,
        protocol: str = "physical",
        n_envs: int = 1,
        record_path: str | os.PathLike[str] | None = None,
        callback_after_eval: BaseCallback | None = None,
        verbose: int = 0,
        episode_seeds: str = "fixed",
    ) -> None:
        super().__init__(callback_after_eval, verbose=check_count("verbose", verbose, minimum=0))
        n_eval_episodes = check_count("n_eval_episodes", n_eval_episodes)
        eval_freq = check_count("eval_freq", eval_freq)
        every_iterations = check_count("every_iterations", every_iterations)
        n_envs = check_count("n_envs", n_envs)
        if isinstance(eval_env, str):  # a task name, its shared env's id or its protagonist view's id
            eval_env = ProtagonistView(eval_env.removesuffix("-Protagonist-v0"))
        self.eval_env = eval_env
        view = self.eval_env.unwrapped
        if not isinstance(view, ProtagonistView):
            raise TypeError(
                f"eval_env must be a ProtagonistView (possibly wrapped), got {type(view).__name__}"
            )
        if view.has_opponent:
            raise ValueError(NO_ADVERSARY)
        self._view = view
        self.grid = _resolve_grid(grid, view.shared_env.task_name)
        for name, values in (
            (self.grid.rows, self.grid.row_values),
            (self.grid.columns, self.grid.column_values),
        ):
            try:
                parameter = view.shared_env.physics_parameter(name)
            except ValueError as error:
                raise ValueError(
                    f"{f'the grid {grid!r}' if isinstance(grid, str) else 'the grid'} varies {name!r}, which "
                    f"the eval env's task cannot ({error}); "
                    "grid=None sweeps the task's own grid"
                ) from None
            for grid_value in values:
                parameter.check(grid_value)
        self.n_eval_episodes = n_eval_episodes
        self.eval_freq = eval_freq
        self.every_iterations = every_iterations
        self.deterministic = check_bool("deterministic", deterministic)
        self.seed = check_count("seed", seed, minimum=0)
        self.protocol = check_protocol(protocol)
        self.episode_seeds = check_choice("episode_seeds", episode_seeds, EPISODE_SEEDS)
        self.eval_envs = [self.eval_env, *(copy.deepcopy(self.eval_env) for _ in range(n_envs - 1))]
        self.record_path = None if record_path is None else Path(record_path)
        self.record = RobustnessRecord.empty(
            self.grid, n_eval_episodes, deterministic, self.seed, protocol, n_envs, episode_seeds
        )
        if self.record_path is not None and self.record_path.exists():
            self.record = self._resumed_record(self.record_path)
        self._set_rewards_from_record()
        self._last_iteration: int | None = None
        self._evaluated_iteration: int | None = None

    def _resumed_record(self, path: Path) -> RobustnessRecord:
        record = load_robustness_record(path)
        if not record.same_protocol(self.record):
            raise ValueError(
                f"{path} holds evaluations of another protocol (grid {record.grid}, "
                f"{record.n_eval_episodes} episodes, deterministic={record.deterministic}, seed {record.seed}, "
                f"protocol {record.protocol!r}, n_envs {record.n_envs}, episode_seeds {record.episode_seeds!r}); "
                "pass the same settings to continue it, or another record_path"
            )
        return record

    def _set_rewards_from_record(self) -> None:
        self.last_mean_reward = float(self.record.robustness[-1]) if len(self.record) else -np.inf
        self.best_mean_reward = float(self.record.robustness.max()) if len(self.record) else -np.inf

    @property
    def last_grid(self) -> np.ndarray | None:
        """The mean return per grid point of the latest evaluation (rows x columns), None before the first."""
        return self.record.grids[-1] if len(self.record) else None

    def _init_callback(self) -> None:
        _check_spaces(self.eval_env, self.model)
        training_env = self.model.get_env()
        if training_env is not None:
            training_env = training_env.unwrapped  # below SB3's VecEnv wrappers
        if isinstance(training_env, DummyVecEnv) and any(
            getattr(env.unwrapped, "shared_env", None) is self._view.shared_env for env in training_env.envs
        ):
            raise ValueError(
                "eval_env is the model's training env: the sweeps would reset and end its training episodes; "
                "pass a separate ProtagonistView (e.g. ProtagonistView(task))"
            )

    def _on_training_start(self) -> None:
        """SB3 mode: refuse to mix a new run into a record, and drop what a resumed run will redo."""
        if not len(self.record):
            return
        if self.model.num_timesteps == 0 and self.record_path is not None:
            raise FileExistsError(
                f"{self.record_path} holds {len(self.record)} evaluations of another run, which a new run "
                "would mix with its own: pass another record_path, or resume that run's model with "
                "learn(reset_num_timesteps=False)"
            )
        later = self.record.timesteps > self.model.num_timesteps
        if later.any():
            warnings.warn(
                f"the robustness record has {int(later.sum())} evaluations after timestep "
                f"{self.model.num_timesteps}, made before the model resumed from that point; they are dropped",
                stacklevel=2,
            )
            self.record = self.record.up_to_timestep(self.model.num_timesteps)
            if self.record_path is not None:
                self.record.save(self.record_path)
            self._set_rewards_from_record()

    def _on_step(self) -> bool:
        if self.n_calls % self.eval_freq == 0:
            return self._evaluate(iteration=None)
        return True

    def on_trainer_start(self, trainer: IterationTrainer) -> None:
        if trainer.iteration == 0 and self.record_path is not None and len(self.record):
            raise FileExistsError(  # a resumed trainer replaces only the evaluations after its checkpoint
                f"{self.record_path} holds {len(self.record)} evaluations of another run, which a new run "
                "would replace: resume that run with AdversarialTrainer.load, or pass another record_path"
            )
        self._bind(trainer)

    def on_iteration_end(self, trainer: IterationTrainer, iteration: int) -> bool:
        """Evaluate after ``iteration`` (counted from 1) if it is due; False asks the trainer to stop."""
        self._bind(trainer)
        self._last_iteration = iteration
        if iteration % self.every_iterations == 0 or iteration == trainer.n_iterations:
            return self._evaluate(iteration)
        return True

    def on_trainer_end(self, trainer: IterationTrainer) -> None:
        """Evaluate the final protagonist if training stopped after an iteration that was not evaluated."""
        if self._last_iteration is not None and self._last_iteration != self._evaluated_iteration:
            self._bind(trainer)
            self._evaluate(self._last_iteration)

    def _bind(self, trainer: IterationTrainer) -> None:
        if getattr(self, "model", None) is not trainer.protagonist:
            self.init_callback(trainer.protagonist)

    def _evaluate(self, iteration: int | None) -> bool:
        start = time.perf_counter()
        returns = evaluate_robustness(
            self.model,
            self.eval_envs,
            self.grid,
            self.n_eval_episodes,
            self.deterministic,
            sweep_seed(
                self.seed, self.episode_seeds, self.model.num_timesteps if iteration is None else iteration
            ),
            self.protocol,
        )
        self.num_timesteps = self.model.num_timesteps
        if iteration is not None and (self.record.iterations >= iteration).any():
            warnings.warn(
                f"the robustness record has evaluations of iteration {iteration} or later, from before the "
                "trainer resumed from an earlier checkpoint; they are replaced by the resumed run's",
                stacklevel=2,
            )
            self.record = self.record.before_iteration(iteration)
        self.record = self.record.append(iteration, self.num_timesteps, returns, time.perf_counter() - start)
        if self.record_path is not None:
            self.record.save(self.record_path)
        self._evaluated_iteration = iteration
        robustness = float(self.record.robustness[-1])
        self.last_mean_reward = robustness
        self.best_mean_reward = max(self.best_mean_reward, robustness)
        if self.verbose >= 1:
            when = f"iteration {iteration}, " if iteration is not None else ""
            print(
                f"Robustness ({when}{self.num_timesteps} steps): {robustness:.2f} over a "
                f"{self.grid.shape[0]}x{self.grid.shape[1]} grid in {self.record.sweep_seconds[-1]:.1f} s"
            )
        self.logger.record("eval/robustness", robustness)
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(self.num_timesteps)
        return self._on_event()


def _resolve_grid(grid: RobustnessGrid | str | None, task_name: str) -> RobustnessGrid:
    if grid is None:
        return robustness_grid(task_name)
    if isinstance(grid, str):
        return robustness_grid(grid)
    if isinstance(grid, RobustnessGrid):
        return grid
    raise TypeError(f"grid must be a RobustnessGrid, a task name or None, got {type(grid).__name__}")
