"""Callbacks of the adversarial trainer: the phase bookkeeping inside ``learn()`` and iteration hooks."""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_uacer.common.checks import check_bool, check_count
from sb3_uacer.common.replay_checkpoint import check_supported

if TYPE_CHECKING:
    from sb3_uacer.adversarial.trainer import AdversarialTrainer


class PhaseCallback(BaseCallback):
    """Ends a ``learn()`` call after exactly ``n_episodes`` episodes and pins the training progress
    (``None``: SB3's own progress).

    Per episode it keeps the learner's undiscounted return and the protagonist's discounted return,
    summed from the shared task reward (``info["task_reward"]``, which both views report), with
    ``task_gamma`` (``None``: the learner's gamma): in an adversary phase that is the protagonist's
    return, not the adversary's.

    SB3 stores a step's transition only after the callbacks returned, so stopping on the step that
    ends the last episode would drop that transition: this callback first does what SB3 would have
    done after the step (store it, update the episode statistics), then stops. For models without
    ``set_training_progress`` it re-pins ``_current_progress_remaining`` at the end of each rollout,
    which is what SB3's ``train()`` reads for its learning-rate schedules.
    """

    model: OffPolicyAlgorithm  # it stores transitions the way SB3's off-policy models do

    def __init__(self, n_episodes: int, progress: float | None, task_gamma: float | None = None) -> None:
        super().__init__()
        self.n_episodes = n_episodes
        self.progress = progress
        self.task_gamma = task_gamma
        self.episode_returns: list[float] = []
        self.discounted_returns: list[float] = []
        self.completed = False
        self._discounted: np.ndarray | None = None
        self._discount: np.ndarray | None = None

    def _on_training_start(self) -> None:
        self._pin_progress()

    def _on_rollout_end(self) -> None:
        self._pin_progress()

    def _pin_progress(self) -> None:
        if self.progress is not None:
            self.model._current_progress_remaining = 1.0 - self.progress

    def _on_step(self) -> bool:
        dones, infos = self.locals["dones"], self.locals["infos"]
        if self._discounted is None or self._discount is None:  # both are set together
            self._discounted, self._discount = np.zeros(len(dones)), np.ones(len(dones))
        self._discounted += self._discount * np.array([info["task_reward"] for info in infos])
        self._discount *= self.model.gamma if self.task_gamma is None else self.task_gamma
        for index, (done, info) in enumerate(zip(dones, infos, strict=True)):
            if done:
                episode = info.get("episode")
                self.episode_returns.append(float(episode["r"]) if episode else math.nan)
                self.discounted_returns.append(float(self._discounted[index]))
                self._discounted[index], self._discount[index] = 0.0, 1.0
        if len(self.episode_returns) < self.n_episodes:
            return True
        model = self.model
        assert model.replay_buffer is not None  # inside learn(), the model is set up
        model._update_info_buffer(infos, dones)
        model._store_transition(
            model.replay_buffer,
            self.locals["buffer_actions"],
            self.locals["new_obs"],
            self.locals["rewards"],
            dones,
            infos,
        )
        model._episode_num += int(np.sum(dones))
        model._on_step()
        self.completed = True
        return False


class StopRecorder(CallbackList):
    """An agent's own callbacks in a phase, recording whether one of them asked to stop.

    ``PhaseCallback`` stops on the step that ends the phase's last episode; a stop the agent's
    callbacks ask for on that same step would otherwise pass for the phase's own end.
    """

    def __init__(self, callbacks: list[BaseCallback]) -> None:
        super().__init__(callbacks)
        self.stopped = False

    def _on_step(self) -> bool:
        keep_going = super()._on_step()
        self.stopped = self.stopped or not keep_going
        return keep_going


class IterationCallback:
    """Base class of iteration-level callbacks; any object with these methods works too.

    ``on_iteration_end`` returns ``False`` to stop training after that iteration.
    """

    def on_trainer_start(self, trainer: AdversarialTrainer) -> None:
        """Called once before the first iteration of a ``train()`` call."""

    def on_iteration_end(self, trainer: AdversarialTrainer, iteration: int) -> bool:
        """Called after iteration ``iteration`` (1-based) finished; ``False`` stops training."""
        return True

    def on_trainer_end(self, trainer: AdversarialTrainer) -> None:
        """Called once after the last iteration of a ``train()`` call."""


class CheckpointEveryIterations(IterationCallback):
    """Writes a resumable checkpoint every ``every`` iterations (and after the last one).

    :param path: the run's checkpoint folder (``AdversarialTrainer.save``'s layout; ``load`` resumes it)
    :param every: iterations between checkpoints (an integer >= 1)
    :param save_replay_buffers: store both agents' replay buffers too (as append-only segments), so
        that a resume is exact; ``False`` writes only the models, and a resumed run starts with
        empty buffers
    """

    def __init__(
        self, path: str | os.PathLike[str], every: int = 1, save_replay_buffers: bool = True
    ) -> None:
        if not isinstance(path, str | os.PathLike):
            raise TypeError(f"path must be a folder's path (str or os.PathLike), got {path!r}")
        self.path = path
        self.every = check_count("every", every)
        self.save_replay_buffers = check_bool("save_replay_buffers", save_replay_buffers)

    def on_trainer_start(self, trainer: AdversarialTrainer) -> None:
        trainer.check_checkpoint_folder(self.path)  # before an iteration is spent, not at the first save
        if self.save_replay_buffers:  # a buffer the checkpoint cannot store fails now, not after an iteration
            for model in trainer.models.values():
                check_supported(model.replay_buffer)

    def resume_kwargs(self) -> dict[str, Any]:
        """The arguments that rebuild this callback when ``AdversarialTrainer.load`` resumes the run."""
        return {"path": str(self.path), "every": self.every, "save_replay_buffers": self.save_replay_buffers}

    def on_iteration_end(self, trainer: AdversarialTrainer, iteration: int) -> bool:
        if iteration % self.every == 0 or iteration == trainer.n_iterations:
            trainer.save(self.path, save_replay_buffers=self.save_replay_buffers)
        return True
