"""UACERSAC: SAC with a diversified ensemble of K critics and the TDU aggregation."""

from __future__ import annotations

import io
import json
import math
import pathlib
import warnings
import zipfile
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import maybe_make_env
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file, open_path
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule, TensorDict
from stable_baselines3.common.utils import FloatSchedule, get_device, polyak_update, update_learning_rate
from stable_baselines3.sac import SAC

from sb3_uacer.common.aggregation import QAggregation, make_aggregation
from sb3_uacer.common.checks import check_bool, check_count, check_kwargs, check_schedule
from sb3_uacer.common.observation_temperature import observation_temperature_kwargs
from sb3_uacer.common.precision import (
    PrecisionFallbackWarning,
    bf16_fallback_reason,
    check_precision,
    compute_dtype,
)
from sb3_uacer.uacer_sac.policies import CnnPolicy, EnsembleCritic, MlpPolicy, MultiInputPolicy, UACERPolicy

SelfUACERSAC = TypeVar("SelfUACERSAC", bound="UACERSAC")

_STATS = ("actor_loss", "critic_loss", "q_mean", "q_target_std", "ent_coef")


def _saved_precision(path: str | pathlib.Path | io.BufferedIOBase) -> Any:
    """The ``precision`` a saved model holds (None if it has none): read from the zip's JSON data only."""
    if isinstance(path, io.BufferedIOBase):
        start = path.tell()
        try:
            return _zip_data_value(path, "precision")
        finally:
            path.seek(start)  # SB3 reads it next
    with open_path(path, "r", verbose=0, suffix="zip") as file:
        return _zip_data_value(file, "precision")


def _zip_data_value(file: io.BufferedIOBase, key: str) -> Any:
    try:
        with zipfile.ZipFile(file) as archive:
            return json.loads(archive.read("data")).get(key)
    except (KeyError, ValueError, zipfile.BadZipFile):
        return None


class UACERSAC(SAC):
    """Uncertainty-Adaptive Critic Ensemble SAC (UACER), an off-policy algorithm like SB3's SAC.

    Each of the K critics regresses onto ``y = r + gamma (1 - d) V(s')`` with
    ``V(s') = Q_Ebar(s', a') - alpha log pi(a' | s')``, ``Q_Ebar`` the aggregate of the K target
    critics; the actor minimises ``alpha log pi(a | s) - Q_E(s, a)``, ``Q_E`` the aggregate of
    the K online critics. The default aggregation is TDU:
    ``mean + beta(n) std``, ``beta(n) = beta0 exp(-lambda n / N) + beta_min``, where n / N is the
    training progress: the fraction of the ``learn()`` budget done, or the value set by an
    external driver through ``set_training_progress`` (the adversarial trainer's n / N).

    Everything SB3's SAC does is kept (this class only replaces its gradient step); the
    parameters below are those that differ or are new. Other parameters: see SB3's ``SAC``.
    One difference in logging: the ``train/`` losses, Q statistics and ``ent_coef`` are the means
    over the gradient steps since the last ``dump_logs`` (SB3's are the last ``train()`` call's),
    summed on the device and recorded after each ``train()``: one host transfer per call, none per
    gradient step, and every dump and callback sees them as it sees SAC's.

    :param learning_rate: learning rate of the actor (a schedule of the progress remaining, as in SB3)
    :param qf_learning_rate: learning rate of the critics; ``None``: ``learning_rate``
    :param ent_coef_learning_rate: learning rate of the entropy coefficient; ``None``: ``learning_rate``
    :param aggregation: how the K values become one: a name of
        ``sb3_uacer.common.aggregation.AGGREGATIONS`` ("tdu", "mean", "constant", "linear", "min",
        "pessimism-dec", "pessimism-inc", "pessimism-min") or a ``QAggregation``
    :param aggregation_kwargs: keyword arguments of the named aggregation (TDU: ``beta0``,
        ``beta_min``, ``decay``)
    :param ent_coef: as in SB3 (``"auto"``, ``"auto_0.005"`` or a number), or ``"observation"``: the
        per-sample temperature is the observation's last component (QARL's adversary, whose
        temperature is drawn per episode and appended to the observation), in the actor loss and
        in the target (from the next observation); not learned
    :param uniform_warmup: act uniformly at random before ``learning_starts`` (SB3's behaviour);
        ``False`` acts with the policy from the first step, as the QARL code the paper builds on
    :param actor_learning_starts: update the actor and the entropy coefficient only once this many
        environment steps were collected (QARL's "warmup transitions", 5000), counted as
        ``learning_starts`` counts them (``num_timesteps``: each env of a VecEnv counts); the critics
        start at ``learning_starts``
    :param precision: ``"fp32"`` (SB3's numerics) or ``"bf16"``: the hidden-layer matmuls of the
        critics (online and target) and of the actor in bfloat16 with fp32 accumulation. On a
        2-core Intel Xeon with AMX (``benchmarks/throughput.md``, 2026-12-15) bf16 gave this many
        times fp32's env steps/s, diversity on / off: K = 2 1.31x / 1.34x on 1 thread, 1.02x /
        1.00x on 2 threads; K = 5 1.65x / 1.70x on 1 thread, 1.45x / 1.41x on 2; K = 10 (1 thread)
        1.92x / 2.05x. It is meant for hardware that multiplies bf16 natively (CPUs with AMX or
        AVX512-BF16, GPUs of compute capability >= 8.0; refused elsewhere, see
        ``sb3_uacer.common.precision``). Weights
        (the target critics' Polyak averages included), optimiser states, the critics' outputs, the
        TDU mean and std, log-probabilities, the TD target, the losses and the entropy coefficient
        stay fp32; rollouts and ``predict`` compute in fp32
    :param policy_kwargs: as in SB3; ``n_critics`` (K, default 5), ``diversity`` (default True) and
        ``net_arch`` (default 3 x 256) set the ensemble
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    policy: UACERPolicy
    critic: EnsembleCritic  # type: ignore[assignment]  # SB3 types it ContinuousCritic, which EnsembleCritic is not
    critic_target: EnsembleCritic  # type: ignore[assignment]  # SB3 types it ContinuousCritic, which EnsembleCritic is not

    def __init__(
        self,
        policy: str | type[UACERPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 3e-4,
        qf_learning_rate: float | Schedule | None = None,
        ent_coef_learning_rate: float | Schedule | None = None,
        aggregation: str | QAggregation = "tdu",
        aggregation_kwargs: dict[str, Any] | None = None,
        uniform_warmup: bool = True,
        actor_learning_starts: int = 0,
        precision: str = "fp32",
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        ent_coef: str | float = "auto",
        target_update_interval: int = 1,
        target_entropy: str | float = "auto",
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        use_sde_at_warmup: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        check_precision(precision)
        self.precision = precision
        self.aggregation = make_aggregation(
            aggregation, **check_kwargs("aggregation_kwargs", aggregation_kwargs)
        )
        self.aggregation_kwargs = aggregation_kwargs
        if env is not None:
            env = maybe_make_env(env, verbose)
        if env is not None and not isinstance(env.action_space, spaces.Box):
            raise ValueError(
                f"UACERSAC needs a continuous (gymnasium.spaces.Box) action space, got {env.action_space}"
            )
        super().__init__(
            policy,
            env,  # type: ignore[arg-type]
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            ent_coef=ent_coef,
            target_update_interval=target_update_interval,
            target_entropy=target_entropy,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            use_sde_at_warmup=use_sde_at_warmup,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        self.qf_learning_rate = qf_learning_rate
        self.uniform_warmup = uniform_warmup
        self.actor_learning_starts = actor_learning_starts
        self.ent_coef_learning_rate = ent_coef_learning_rate
        self._progress_override: float | None = None
        if _init_setup_model:
            self._setup_model()

    def _check_arguments(self) -> None:
        """Refuse bad arguments before any network is built.

        Run by ``_setup_model``, hence also by ``load``, which sets its keyword overrides as
        attributes without calling the constructor.
        """
        policy = self.policy_class
        if not (isinstance(policy, type) and issubclass(policy, UACERPolicy)):
            name = f"{policy.__module__}.{policy.__qualname__}" if isinstance(policy, type) else repr(policy)
            raise ValueError(
                "policy must be UACERPolicy or a subclass ('MlpPolicy', 'CnnPolicy', 'MultiInputPolicy'), "
                f"got {name}; a model saved by another algorithm loads with that algorithm's load()"
            )
        self.actor_learning_starts = check_count(
            "actor_learning_starts", self.actor_learning_starts, minimum=0
        )
        self.uniform_warmup = check_bool("uniform_warmup", self.uniform_warmup)
        # SB3 builds the optimisers with learning_rate only (Adam refuses NaN there, not inf): Adam never
        # sees the other two. A rate left None is learning_rate's, checked (and named) as learning_rate.
        for name in ("learning_rate", "qf_learning_rate", "ent_coef_learning_rate"):
            rate = getattr(self, name)
            if rate is None:
                continue
            if name != "learning_rate":  # SB3's own, whose type its FloatSchedule checks (an assert)
                rate = check_schedule(name, rate)
                setattr(self, name, rate)
            start = FloatSchedule(rate)(1.0)
            if not (math.isfinite(start) and start >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {start} at the start of training")

    def _setup_model(self) -> None:
        self._check_arguments()
        self.qf_lr_schedule = FloatSchedule(
            self.learning_rate if self.qf_learning_rate is None else self.qf_learning_rate
        )
        self.ent_coef_lr_schedule = FloatSchedule(
            self.learning_rate if self.ent_coef_learning_rate is None else self.ent_coef_learning_rate
        )
        dtype = compute_dtype(self.precision, self.device)  # refuses bf16 where the hardware lacks it
        if not isinstance(self.aggregation, QAggregation):  # a name given to load(), as the zoo does
            kwargs = check_kwargs("aggregation_kwargs", self.aggregation_kwargs)
            self.aggregation = make_aggregation(self.aggregation, **kwargs)
        self.temperature_from_observation = self.ent_coef == "observation"
        if self.temperature_from_observation:
            # SAC's coefficient fixed at 1 times an actor that weights log pi by the observed temperature
            self.policy_kwargs = observation_temperature_kwargs(self.policy_kwargs)
            self.ent_coef = 1.0
            super()._setup_model()
            self.ent_coef = "observation"
        else:
            super()._setup_model()
        if dtype != th.float32:
            self.policy.set_compute_dtype(dtype)
        # The drawn critic activations become part of the saved policy_kwargs, so load() rebuilds
        # the same architecture before restoring the weights.
        self.policy_kwargs = {**self.policy_kwargs, "critic_activations": self.policy.critic_activations}
        self._train_stats = th.zeros(len(_STATS), device=self.device)
        self._n_stat_steps = 0
        self._ent_coef_loss_sum = th.zeros((), device=self.device)
        self._n_ent_coef_steps = 0

    def set_parameters(
        self,
        load_path_or_dict: str | TensorDict,
        exact_match: bool = True,
        device: th.device | str = "auto",
    ) -> None:
        """SB3's, and the critics' activations follow the loaded weights into the saved policy_kwargs."""
        super().set_parameters(load_path_or_dict, exact_match, device)
        self.policy_kwargs = {**self.policy_kwargs, "critic_activations": self.policy.critic_activations}

    @property
    def training_progress(self) -> float:
        """n / N in [0, 1]: drives beta(n) and every learning-rate schedule."""
        return min(max(1.0 - self._current_progress_remaining, 0.0), 1.0)

    @property
    def beta(self) -> float:
        """The aggregation's uncertainty coefficient at the current progress (NaN for ``min``)."""
        return self.aggregation.beta(self.training_progress)

    def set_training_progress(self, progress: float | None) -> None:
        """Fix n / N from outside (e.g. the adversarial iteration), or ``None`` to follow ``learn()``.

        SB3 recomputes the progress inside each ``learn()`` call from that call's budget, so a
        driver that calls ``learn()`` repeatedly for short phases sets the global progress here.
        The value holds for ``learn(reset_num_timesteps=False)``; a fresh ``learn()`` (which resets
        the step count) drops it, and it is not saved with the model.
        """
        if progress is not None:
            if not 0.0 <= progress <= 1.0:
                raise ValueError(f"training progress must lie in [0, 1], got {progress}")
            self._current_progress_remaining = 1.0 - progress
        self._progress_override = progress

    def _update_current_progress_remaining(self, num_timesteps: int, total_timesteps: int) -> None:
        if self._progress_override is None:
            super()._update_current_progress_remaining(num_timesteps, total_timesteps)

    def _update_learning_rates(self) -> None:
        """Set actor, critic and entropy-coefficient learning rates from their own schedules."""
        progress_remaining = self._current_progress_remaining
        self.logger.record("train/learning_rate", self.lr_schedule(progress_remaining))
        self.logger.record("train/qf_learning_rate", self.qf_lr_schedule(progress_remaining))
        update_learning_rate(self.actor.optimizer, self.lr_schedule(progress_remaining))
        update_learning_rate(self.critic.optimizer, self.qf_lr_schedule(progress_remaining))
        if self.ent_coef_optimizer is not None:
            update_learning_rate(self.ent_coef_optimizer, self.ent_coef_lr_schedule(progress_remaining))

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rates()
        progress = self.training_progress
        update_actor = self.num_timesteps >= self.actor_learning_starts
        for gradient_step in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            if isinstance(discounts, th.Tensor):
                discounts = discounts.flatten()
            if self.use_sde:
                self.actor.reset_noise()

            actions_pi, log_prob = self.actor.action_log_prob(replay_data.observations)
            ent_coef = self._ent_coef_step(log_prob) if update_actor else self._current_ent_coef()

            with th.no_grad():
                next_actions, next_log_prob = self.actor.action_log_prob(replay_data.next_observations)
                next_q_members = self.critic_target(replay_data.next_observations, next_actions)
                next_value = self.aggregation(next_q_members, progress) - ent_coef * next_log_prob
                target_q = (
                    replay_data.rewards.flatten() + (1 - replay_data.dones.flatten()) * discounts * next_value
                )

            q_members = self.critic(replay_data.observations, replay_data.actions)
            critic_loss = 0.5 * (q_members - target_q).pow(2).mean(dim=1).sum()
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            q_pi = self.aggregation(
                self.critic(replay_data.observations, actions_pi, detach_weights=True), progress
            )
            actor_loss = (ent_coef * log_prob - q_pi).mean()
            if update_actor:
                self.actor.optimizer.zero_grad()
                actor_loss.backward()
                self.actor.optimizer.step()

            if gradient_step % self.target_update_interval == 0:
                with th.no_grad():
                    th._foreach_lerp_(
                        list(self.critic_target.parameters()), list(self.critic.parameters()), self.tau
                    )
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)

            with th.no_grad():
                self._train_stats += th.stack(
                    [
                        actor_loss,
                        critic_loss,
                        q_members.mean(),
                        next_q_members.std(dim=0).mean(),
                        (
                            replay_data.observations[:, -1] if self.temperature_from_observation else ent_coef
                        ).mean(),
                    ]
                )
            self._n_stat_steps += 1

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        beta = self.beta
        if not math.isnan(beta):  # min has none; a NaN would make the JSON logger's rows invalid JSON
            self.logger.record("train/beta", beta)
        self.logger.record("train/progress", progress)
        self._record_train_stats()

    def _current_ent_coef(self) -> th.Tensor:
        if self.log_ent_coef is None:
            return self.ent_coef_tensor
        return th.exp(self.log_ent_coef.detach())

    def _ent_coef_step(self, log_prob: th.Tensor) -> th.Tensor:
        """The entropy coefficient for this step, after its own gradient step when it is learned."""
        ent_coef = self._current_ent_coef()
        if self.ent_coef_optimizer is None or self.log_ent_coef is None:
            return ent_coef
        assert isinstance(self.target_entropy, float)  # a number since _setup_model (as SB3's SAC asserts)
        ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
        self.ent_coef_optimizer.zero_grad()
        ent_coef_loss.backward()
        self.ent_coef_optimizer.step()
        self._ent_coef_loss_sum += ent_coef_loss.detach()
        self._n_ent_coef_steps += 1
        return ent_coef

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        return super()._sample_action(learning_starts if self.uniform_warmup else 0, action_noise, n_envs)

    def _record_train_stats(self) -> None:
        """Record the means of the training statistics since the last ``dump_logs``.

        The sums stay on the device between records: one host transfer per record, none per
        gradient step.
        """
        if not (self._n_stat_steps or self._n_ent_coef_steps):
            return
        *sums, ent_coef_loss_sum = th.cat([self._train_stats, self._ent_coef_loss_sum.view(1)]).tolist()
        if self._n_ent_coef_steps:  # as SB3's SAC: only when the coefficient is learned (and was)
            self.logger.record("train/ent_coef_loss", ent_coef_loss_sum / self._n_ent_coef_steps)
        if self._n_stat_steps:
            for name, total in zip(_STATS, sums, strict=True):
                self.logger.record(f"train/{name}", total / self._n_stat_steps)

    def _reset_train_stats(self) -> None:
        self._train_stats.zero_()
        self._n_stat_steps = 0
        self._ent_coef_loss_sum.zero_()
        self._n_ent_coef_steps = 0

    def dump_logs(self) -> None:
        self._record_train_stats()  # again: another dump (e.g. EvalCallback's) may have taken them
        super().dump_logs()
        self._reset_train_stats()

    def learn(
        self: SelfUACERSAC,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "UACERSAC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfUACERSAC:
        if reset_num_timesteps:  # a fresh run follows its own budget, not a driver's last progress
            self._progress_override = None
            self._reset_train_stats()  # and its means begin with its own gradient steps
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    @classmethod
    def load(
        cls: type[SelfUACERSAC],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfUACERSAC:
        """SB3's ``load``; an ``aggregation`` given here comes with its own ``aggregation_kwargs``.

        The saved aggregation is an object, so ``aggregation_kwargs`` alone cannot rebuild it (SB3 would
        set them aside unused), and the saved kwargs belong to the saved aggregation, not a new one.
        ``policy_kwargs`` given without ``critic_activations`` get the saved ones (the critics' draw,
        which the model added to its ``policy_kwargs``; SB3 refuses any difference from the saved).
        A model trained with ``precision="bf16"`` loads with ``"fp32"`` and a warning where the device
        has no native bf16 (as SB3 loads a GPU's model on a CPU), unless ``precision`` is given.
        """
        if "precision" not in kwargs:
            reason = bf16_fallback_reason(_saved_precision(path), get_device(device))
            if reason is not None:
                warnings.warn(PrecisionFallbackWarning(reason), stacklevel=2)
                kwargs["precision"] = "fp32"
        if "policy_kwargs" in kwargs and "critic_activations" not in (kwargs["policy_kwargs"] or {}):
            start = path.tell() if isinstance(path, io.BufferedIOBase) else 0
            data, _, _ = load_from_zip_file(path, device="cpu", custom_objects=custom_objects)
            if isinstance(path, io.BufferedIOBase):  # SB3 reads it again
                path.seek(start)
            saved = (data or {}).get("policy_kwargs", {})
            if "critic_activations" in saved:
                kwargs["policy_kwargs"] = {
                    **(kwargs["policy_kwargs"] or {}),
                    "critic_activations": saved["critic_activations"],
                }
        if "aggregation_kwargs" in kwargs and "aggregation" not in kwargs:
            raise ValueError(
                f"aggregation_kwargs {kwargs['aggregation_kwargs']} given to load() without aggregation: "
                "the saved aggregation is an object, not a name, so give the name they are for too, "
                "e.g. load(path, aggregation='tdu', aggregation_kwargs=...)"
            )
        if "aggregation" in kwargs:
            kwargs.setdefault("aggregation_kwargs", None)
            # refused here as the constructor refuses them (an instance with kwargs, a bad name)
            make_aggregation(
                kwargs["aggregation"], **check_kwargs("aggregation_kwargs", kwargs["aggregation_kwargs"])
            )
        return super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_train_stats", "_ent_coef_loss_sum", "_progress_override"]
