"""PreconditionedSGLD against its documented update, hand-computed with the same noise draws."""

import copy
import io
import math

import numpy as np
import pytest
import torch

from sb3_uacer.adversarial.mixedne_ld import REFERENCE_SGLD_KWARGS
from sb3_uacer.adversarial.sgld import PreconditionedSGLD

torch.set_num_threads(1)


def _param(values: torch.Tensor) -> torch.nn.Parameter:
    return torch.nn.Parameter(values.clone().to(torch.float64))


def test_literal_numbers_without_noise() -> None:
    # g = 2, beta = 0.75, eps = 1: V = 0.25 * 4 = 1, G = 1 / (1 + 1) = 0.5, step = 0.5 * 0.5 * 2 = 0.5.
    # Then g = 1: V = 0.75 * 1 + 0.25 * 1 = 1, G = 0.5, step = 0.5 * 0.5 * 1 = 0.25.
    theta = _param(torch.tensor([1.0]))
    opt = PreconditionedSGLD([theta], lr=0.5, beta=0.75, eps=1.0, noise=0.0)
    theta.grad = torch.tensor([2.0], dtype=torch.float64)
    opt.step()
    assert theta.item() == 0.5
    theta.grad = torch.tensor([1.0], dtype=torch.float64)
    opt.step()
    assert theta.item() == 0.25


def test_two_steps_match_formula_with_same_noise_draws() -> None:
    lr, beta, eps, noise, decay = 0.01, 0.9, 1e-3, 0.1, 0.2
    theta0 = torch.linspace(-1.0, 1.0, 12, dtype=torch.float64).reshape(3, 4)
    g1 = torch.linspace(0.5, -2.0, 12, dtype=torch.float64).reshape(3, 4)
    g2 = torch.linspace(-0.3, 1.7, 12, dtype=torch.float64).reshape(3, 4)

    theta = _param(theta0)
    opt = PreconditionedSGLD(
        [theta], lr=lr, beta=beta, eps=eps, noise=noise, noise_decay=decay,
        generator=torch.Generator().manual_seed(123),
    )  # fmt: skip
    for g in (g1, g2):
        theta.grad = g.clone()
        opt.step()

    reference = torch.Generator().manual_seed(123)
    xi1 = torch.randn(3, 4, generator=reference, dtype=torch.float64)
    xi2 = torch.randn(3, 4, generator=reference, dtype=torch.float64)
    v1 = (1 - beta) * g1**2
    G1 = 1 / (eps + v1.sqrt())
    theta1 = theta0 - lr * G1 * g1 + math.sqrt(2 * lr) * noise * G1.sqrt() * xi1
    v2 = beta * v1 + (1 - beta) * g2**2
    G2 = 1 / (eps + v2.sqrt())
    sigma1 = noise * (1 - decay)
    theta2 = theta1 - lr * G2 * g2 + math.sqrt(2 * lr) * sigma1 * G2.sqrt() * xi2

    torch.testing.assert_close(theta.detach(), theta2, rtol=1e-12, atol=1e-14)
    assert opt.state[theta]["step"] == 2


@pytest.mark.parametrize("time_scale", [1.0, 1.5])
def test_noise_and_lr_decay_geometrically(time_scale: float) -> None:
    """``noise_time_scale=1`` is the paper's (1 - decay)^t, 1.5 the QARL code's (see the next test)."""
    # beta = 0 and a constant gradient make G = 1 / (eps + |g|) constant, so each increment is
    # -lr_t * G * g + sqrt(2 lr_t) * sigma_t * sqrt(G) * xi_t with known G, and sigma_t can be read back.
    lr, eps, noise, noise_decay, lr_decay = 0.04, 0.5, 1.0, 0.5, 0.25
    g = torch.full((1000,), 1.5, dtype=torch.float64)
    G = 1 / (eps + 1.5)
    theta = _param(torch.zeros(1000))
    opt = PreconditionedSGLD(
        [theta], lr=lr, beta=0.0, eps=eps, noise=noise, noise_decay=noise_decay, lr_decay=lr_decay,
        noise_time_scale=time_scale, generator=torch.Generator().manual_seed(7),
    )  # fmt: skip
    reference = torch.Generator().manual_seed(7)
    for t in range(5):
        before = theta.detach().clone()
        theta.grad = g.clone()
        opt.step()
        xi = torch.randn(1000, generator=reference, dtype=torch.float64)
        lr_t = lr * (1 - lr_decay) ** t
        sigma_hat = (theta.detach() - before + lr_t * G * g) / (math.sqrt(2 * lr_t * G) * xi)
        torch.testing.assert_close(
            sigma_hat, torch.full_like(sigma_hat, noise * 0.5 ** (time_scale * t)), rtol=1e-8, atol=0
        )


def test_the_reference_settings_reproduce_the_qarl_codes_twice_decayed_noise() -> None:
    """The QARL code's noise at its actors' step t, computed its way, is REFERENCE_SGLD_KWARGS' schedule.

    Its optimiser multiplies the base noise by (1 - 5e-5)^t (t: the optimiser's own steps), and
    ``sac_ld.py`` sets that base to 1e-3 (1 - 5e-5)^(j / 2) before gradient step j (j counts every
    step, the ~667 critic-only ones between 3000 and 5000 transitions, one per 3 env steps, included).
    """
    first_actor_step = (5000 - 3000) // 3
    t = np.arange(0, 200 * 5 * 500 // 3, 97, dtype=np.float64)  # a paper run's actor steps
    reference = 1e-3 * (1 - 5e-5) ** ((first_actor_step + t) / 2) * (1 - 5e-5) ** t
    kwargs = REFERENCE_SGLD_KWARGS
    ours = kwargs["noise"] * (1 - kwargs["noise_decay"]) ** (kwargs["noise_time_scale"] * t)
    np.testing.assert_allclose(ours, reference, rtol=1e-4)
    assert kwargs["lr_decay"] == 1e-5  # its learning rate: lr (1 - 1e-5)^t


@pytest.mark.parametrize("centered", [False, True])
def test_zero_noise_is_rmsprop_and_draws_nothing(centered: bool) -> None:
    target = torch.linspace(-3.0, 3.0, 10, dtype=torch.float64)
    theta_sgld = _param(torch.zeros(10))
    theta_rms = _param(torch.zeros(10))
    generator = torch.Generator().manual_seed(0)
    generator_state = generator.get_state()
    sgld = PreconditionedSGLD(
        [theta_sgld], lr=0.05, beta=0.95, eps=1e-6, noise=0.0, centered=centered, generator=generator
    )
    rms = torch.optim.RMSprop([theta_rms], lr=0.05, alpha=0.95, eps=1e-6, centered=centered)
    for _ in range(25):
        for theta, opt in ((theta_sgld, sgld), (theta_rms, rms)):
            opt.zero_grad()
            ((theta - target) ** 2 * torch.arange(1.0, 11.0)).sum().backward()
            opt.step()
    torch.testing.assert_close(theta_sgld.detach(), theta_rms.detach(), rtol=1e-12, atol=1e-14)
    assert not torch.equal(theta_sgld.detach(), torch.zeros(10, dtype=torch.float64))
    assert torch.equal(generator.get_state(), generator_state)


def _loss(model: torch.nn.Module, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    return ((model(x) - y) ** 2).mean()


def test_state_dict_round_trip_continues_like_an_uninterrupted_run() -> None:
    torch.manual_seed(0)
    x = torch.randn(32, 3, dtype=torch.float64)
    y = torch.randn(32, 2, dtype=torch.float64)
    model = torch.nn.Linear(3, 2).to(torch.float64)
    kwargs = dict(lr=1e-2, beta=0.9, noise=1e-2, noise_decay=0.1, lr_decay=0.05, centered=True)
    opt = PreconditionedSGLD(model.parameters(), generator=torch.Generator().manual_seed(1), **kwargs)

    def run(model: torch.nn.Module, opt: PreconditionedSGLD, steps: int) -> None:
        for _ in range(steps):
            opt.zero_grad()
            _loss(model, x, y).backward()
            opt.step()

    run(model, opt, 4)
    model_checkpoint = copy.deepcopy(model.state_dict())
    buffer = io.BytesIO()
    torch.save(opt.state_dict(), buffer)
    run(model, opt, 4)

    resumed = torch.nn.Linear(3, 2).to(torch.float64)
    resumed.load_state_dict(model_checkpoint)
    resumed_opt = PreconditionedSGLD(
        resumed.parameters(), generator=torch.Generator().manual_seed(999), **kwargs
    )
    buffer.seek(0)
    resumed_opt.load_state_dict(torch.load(buffer, weights_only=True))
    assert resumed_opt.state[resumed.weight]["step"] == 4
    run(resumed, resumed_opt, 4)

    for original, restored in zip(model.parameters(), resumed.parameters(), strict=True):
        assert torch.equal(original, restored)


def test_deepcopy_keeps_the_generator() -> None:
    theta = _param(torch.zeros(5))
    theta.grad = torch.ones(5, dtype=torch.float64)
    opt = PreconditionedSGLD([theta], noise=1.0, generator=torch.Generator().manual_seed(3))
    twin = copy.deepcopy(opt)
    twin.param_groups[0]["params"][0].grad = torch.ones(5, dtype=torch.float64)
    opt.step()
    twin.step()
    assert not torch.equal(theta.detach(), torch.zeros(5, dtype=torch.float64))
    assert torch.equal(theta.detach(), twin.param_groups[0]["params"][0].detach())


def test_parameters_without_gradient_are_skipped_and_draw_no_noise() -> None:
    frozen = _param(torch.ones(4))
    active = _param(torch.zeros(3))
    generator = torch.Generator().manual_seed(5)
    opt = PreconditionedSGLD([frozen, active], noise=1.0, generator=generator)
    active.grad = torch.ones(3, dtype=torch.float64)
    opt.step()
    assert torch.equal(frozen.detach(), torch.ones(4, dtype=torch.float64))
    assert frozen not in opt.state
    reference = torch.Generator().manual_seed(5)
    torch.randn(3, generator=reference, dtype=torch.float64)
    assert torch.equal(generator.get_state(), reference.get_state())


def test_maximize_equals_minimising_the_negated_gradient() -> None:
    g = torch.tensor([0.3, -1.2, 2.0], dtype=torch.float64)
    up = _param(torch.zeros(3))
    down = _param(torch.zeros(3))
    up.grad, down.grad = g.clone(), -g.clone()
    PreconditionedSGLD([up], maximize=True, generator=torch.Generator().manual_seed(2)).step()
    PreconditionedSGLD([down], generator=torch.Generator().manual_seed(2)).step()
    assert torch.equal(up.detach(), down.detach())
    assert (up.detach() > 0).tolist() == [True, False, True]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"lr": -0.1}, r"lr=-0.1: must be >= 0"),
        ({"lr": float("nan")}, r"lr=nan: must be >= 0"),
        ({"beta": 1.0}, r"beta=1.0: must be in \[0, 1\)"),
        ({"beta": -0.5}, r"beta=-0.5: must be in \[0, 1\)"),
        ({"eps": 0.0}, r"eps=0.0: must be > 0"),
        ({"noise": -1e-3}, r"noise=-0.001: must be >= 0"),
        ({"noise_decay": 1.0}, r"noise_decay=1.0: must be in \[0, 1\)"),
        ({"lr_decay": -0.1}, r"lr_decay=-0.1: must be in \[0, 1\)"),
        ({"noise_time_scale": -1.0}, r"noise_time_scale=-1.0: must be >= 0"),
    ],
)
def test_bad_hyperparameters_are_named_with_their_range(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        PreconditionedSGLD([_param(torch.zeros(2))], **kwargs)


def test_bad_per_group_hyperparameter_is_rejected() -> None:
    opt = PreconditionedSGLD([_param(torch.zeros(2))])
    with pytest.raises(ValueError, match=r"eps=-1.0: must be > 0"):
        opt.add_param_group({"params": [_param(torch.zeros(2))], "eps": -1.0})
