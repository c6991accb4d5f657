"""RMSProp-preconditioned stochastic gradient Langevin dynamics, the actor optimiser of SAC MixedNE-LD.

MixedNE-LD (Kamalaruban et al., NeurIPS 2020) trains both actors with preconditioned SGLD (Li et al.,
AAAI 2016, "Preconditioned SGLD for deep neural networks"): an RMSProp step plus Gaussian "thermal"
noise shaped by the same preconditioner, so that the actors sample from a distribution over policies
instead of converging to one saddle point. The UACER paper's table gives the numbers used here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, overload

import torch
from torch.optim import Optimizer
from torch.optim.optimizer import ParamsT


class PreconditionedSGLD(Optimizer):
    r"""Preconditioned SGLD with RMSProp preconditioner and exponentially decaying thermal noise.

    For every parameter ``theta`` with gradient ``g`` (``-g`` with ``maximize=True``), at its step
    ``t = 0, 1, 2, ...`` (the number of steps this parameter has already taken)::

        V      <- beta * V + (1 - beta) * g * g                  (V starts at 0)
        G       = 1 / (eps + sqrt(V))                             (element-wise preconditioner)
        lr_t    = lr * (1 - lr_decay) ** t
        sigma_t = noise * (1 - noise_decay) ** (noise_time_scale * t)
        theta  <- theta - lr_t * G * g + sqrt(2 * lr_t) * sigma_t * sqrt(G) * xi,   xi ~ N(0, I)

    With ``centered=True`` the second moment is centred as in centred RMSProp: ``M <- beta * M +
    (1 - beta) * g`` and ``G = 1 / (eps + sqrt(max(V - M * M, 0)))``.

    The noise scale ``sqrt(2 * lr_t) * sigma_t * sqrt(G)`` is the preconditioned Langevin step of Li et
    al. 2016 (noise covariance ``2 * lr * G``, here tempered by ``sigma_t``), and is what the SGLD
    optimiser of the QARL code base (AryamanReddi99/quantal-adversarial-rl,
    ``mushroom_rl_extensions/utils/optimizers.py``), on which the UACER experiments were built,
    computes: it draws a normal of standard deviation ``sqrt(1 / (lr_t * (eps + sqrt(V))))``, scales it
    by ``sqrt(2) * sigma_t`` and subtracts ``lr_t`` times it. The defaults are the paper's table; that
    code also decays the learning rate (``lr_decay=1e-5``) and its noise with ``1.5 t`` from a slightly
    lower start (``sb3_uacer.adversarial.mixedne_ld.REFERENCE_SGLD_KWARGS`` has its settings and why).

    Note that entries whose gradient is exactly zero have ``G = 1 / eps`` and so receive the largest
    noise, ``sqrt(2 * lr_t / eps) * sigma_t``; this is the algorithm, not a bug.

    Noise comes from ``generator`` when one is given (its state is then part of ``state_dict()``, so a
    checkpoint resumes bit-identically), otherwise from torch's global RNG of the parameter's device,
    whose state is not part of the optimiser. Parameters without a gradient are skipped and draw no
    noise. When ``sigma_t`` is 0 no noise is drawn and the update is exactly ``torch.optim.RMSprop``
    without momentum. Hyperparameters may differ per parameter group; state (``step``,
    ``square_avg``, ``grad_avg``) is per parameter, as in torch's own optimisers.

    :param params: parameters or parameter groups to optimise
    :param lr: learning rate (paper: actor learning rate 1e-4), >= 0
    :param beta: RMSProp decay of the squared-gradient average (paper 0.999), in [0, 1)
    :param eps: added to ``sqrt(V)`` before inverting (paper 1e-8), > 0
    :param noise: initial thermal noise ``sigma_0`` (paper 1e-3), >= 0
    :param noise_decay: per-step decay of the thermal noise (paper 5e-5), in [0, 1)
    :param lr_decay: per-step decay of the learning rate (QARL code 1e-5, paper none), in [0, 1)
    :param noise_time_scale: the noise decays with ``noise_time_scale * t``: 1 (the paper's
        ``(1 - 5e-5)^t``) or 1.5 (the QARL code, which decays it twice), >= 0
    :param centered: use the centred second moment
    :param maximize: ascend the objective instead of descending it
    :param generator: source of the Gaussian noise; ``None`` uses torch's global RNG
    """

    def __init__(
        self,
        params: ParamsT,
        lr: float = 1e-4,
        beta: float = 0.999,
        eps: float = 1e-8,
        noise: float = 1e-3,
        noise_decay: float = 5e-5,
        lr_decay: float = 0.0,
        noise_time_scale: float = 1.0,
        centered: bool = False,
        maximize: bool = False,
        generator: torch.Generator | None = None,
    ) -> None:
        self._generator = generator
        defaults = dict(
            lr=lr,
            beta=beta,
            eps=eps,
            noise=noise,
            noise_decay=noise_decay,
            lr_decay=lr_decay,
            noise_time_scale=noise_time_scale,
            centered=centered,
            maximize=maximize,
        )
        super().__init__(params, defaults)

    def add_param_group(self, param_group: dict[str, Any]) -> None:
        """Add a group and check its hyperparameters, so a bad per-group value fails here, not mid-run."""
        super().add_param_group(param_group)
        _check_hyperparameters(self.param_groups[-1])

    @overload
    def step(self, closure: None = None) -> None: ...

    @overload
    def step(self, closure: Callable[[], float]) -> float: ...

    @torch.no_grad()
    def step(self, closure: Callable[[], float] | None = None) -> float | None:
        """Take one SGLD step for every parameter that has a gradient (see the class docstring)."""
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            beta, eps = group["beta"], group["eps"]
            for param in group["params"]:
                if param.grad is None:
                    continue
                if param.grad.is_sparse:
                    raise RuntimeError("PreconditionedSGLD does not support sparse gradients")
                grad = -param.grad if group["maximize"] else param.grad
                state = self.state[param]
                if not state:
                    state["step"] = 0
                    state["square_avg"] = torch.zeros_like(param, memory_format=torch.preserve_format)
                t = state["step"]

                square_avg = state["square_avg"]
                square_avg.mul_(beta).addcmul_(grad, grad, value=1.0 - beta)
                if group["centered"]:
                    if "grad_avg" not in state:
                        state["grad_avg"] = torch.zeros_like(param, memory_format=torch.preserve_format)
                    grad_avg = state["grad_avg"]
                    grad_avg.mul_(beta).add_(grad, alpha=1.0 - beta)
                    second_moment = square_avg.addcmul(grad_avg, grad_avg, value=-1.0).clamp_(min=0.0)
                else:
                    second_moment = square_avg
                precond = second_moment.sqrt().add_(eps).reciprocal_()

                lr_t = group["lr"] * (1.0 - group["lr_decay"]) ** t
                sigma_t = group["noise"] * (1.0 - group["noise_decay"]) ** (
                    group.get("noise_time_scale", 1.0) * t
                )
                param.addcmul_(precond, grad, value=-lr_t)
                if sigma_t > 0.0:
                    xi = self._standard_normal(param)
                    param.addcmul_(precond.sqrt_(), xi, value=math.sqrt(2.0 * lr_t) * sigma_t)
                state["step"] = t + 1
        return loss

    def _standard_normal(self, param: torch.Tensor) -> torch.Tensor:
        """Draw xi ~ N(0, I) shaped like ``param``, from the optimiser's generator if it has one."""
        if self._generator is None:
            return torch.randn_like(param, memory_format=torch.preserve_format)
        generator = self._generator
        xi = torch.randn(param.shape, generator=generator, dtype=param.dtype, device=generator.device)
        return xi.to(param.device)

    def state_dict(self) -> dict[str, Any]:
        """Torch's optimiser state plus the noise generator's state, so a resumed run draws the same noise."""
        state_dict = super().state_dict()
        if self._generator is not None:
            state_dict["generator_state"] = self._generator.get_state()
        return state_dict

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Restore torch's optimiser state and, when both sides have one, the noise generator's state."""
        generator_state = state_dict.get("generator_state")
        super().load_state_dict({key: value for key, value in state_dict.items() if key != "generator_state"})
        if generator_state is not None and self._generator is not None:
            self._generator.set_state(generator_state)

    def __getstate__(self) -> dict[str, Any]:
        """Keep the generator when the optimiser is pickled or deep-copied (torch's version drops it)."""
        state = super().__getstate__()
        state["_generator"] = self._generator
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Restore a pickled optimiser; one pickled by torch's own ``__getstate__`` has no generator."""
        super().__setstate__(state)
        self.__dict__.setdefault("_generator", None)


def _check_hyperparameters(group: dict[str, Any]) -> None:
    """Raise a ValueError that names the bad value and its allowed range."""
    if not group["lr"] >= 0.0:
        raise ValueError(f"Invalid learning rate lr={group['lr']}: must be >= 0")
    if not 0.0 <= group["beta"] < 1.0:
        raise ValueError(f"Invalid RMSProp decay beta={group['beta']}: must be in [0, 1)")
    if not group["eps"] > 0.0:
        raise ValueError(f"Invalid eps={group['eps']}: must be > 0")
    if not group["noise"] >= 0.0:
        raise ValueError(f"Invalid thermal noise noise={group['noise']}: must be >= 0")
    if not group["noise_time_scale"] >= 0.0:
        raise ValueError(f"Invalid noise_time_scale={group['noise_time_scale']}: must be >= 0")
    for name in ("noise_decay", "lr_decay"):
        if not 0.0 <= group[name] < 1.0:
            raise ValueError(f"Invalid {name}={group[name]}: must be in [0, 1)")
