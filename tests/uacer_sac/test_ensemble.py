"""The vectorized ensemble equals K independent MLPs, and diversity does what it says."""

from collections.abc import Iterator

import pytest
import torch as th
from torch import nn

from sb3_uacer.common.torch_layers import (
    ACTIVATIONS,
    EnsembleMLP,
    MemberActivations,
    draw_activations,
    member_groups,
)

MIXED = [
    ["relu", "elu", "leaky_relu"],
    ["relu", "relu", "elu"],
    ["elu", "relu", "elu"],
    ["leaky_relu", "leaky_relu", "relu"],
    ["elu", "leaky_relu", "relu"],
]


def member_as_mlp(ensemble: EnsembleMLP, k: int, activations: list[str]) -> nn.Sequential:
    """Member k copied into an ordinary nn.Sequential of nn.Linear layers."""
    layers: list[nn.Module] = []
    for weight, bias, name in zip(ensemble.weights, ensemble.biases, activations, strict=True):
        linear = nn.Linear(weight.shape[1], weight.shape[2]).double()
        linear.weight.data.copy_(weight[k].T)
        linear.bias.data.copy_(bias[k, 0])
        layers += [linear, ACTIVATIONS[name]()]
    out = nn.Linear(ensemble.out_weight.shape[2], 1).double()
    out.weight.data.copy_(ensemble.out_weight[k])
    out.bias.data.copy_(ensemble.out_bias[k])
    return nn.Sequential(*layers, out)


@pytest.fixture
def two_threads() -> Iterator[None]:
    before = th.get_num_threads()
    th.set_num_threads(2)
    yield
    th.set_num_threads(before)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("activations", [MIXED, None])
def test_vectorized_equals_independent_mlps(
    activations: list[list[str]] | None, threads: int, request: pytest.FixtureRequest
) -> None:
    if threads == 2:
        request.getfixturevalue("two_threads")  # 5 members on 2 threads: groups of 4 and 1
    th.manual_seed(0)
    ensemble = EnsembleMLP(5, 6, [8, 7, 5], activations=activations, diverse_init=True).double()
    names = activations or [["relu"] * 3] * 5
    mlps = [member_as_mlp(ensemble, k, names[k]) for k in range(5)]
    x = th.randn(10, 6, dtype=th.float64, requires_grad=True)
    weights = th.randn(5, 10, dtype=th.float64)

    out = ensemble(x)
    assert out.shape == (5, 10)
    (out * weights).sum().backward()
    x_grad = x.grad.clone()
    x.grad = None
    expected = th.stack([mlp(x).squeeze(-1) for mlp in mlps])
    (expected * weights).sum().backward()

    th.testing.assert_close(out, expected)
    th.testing.assert_close(x_grad, x.grad)
    for k, mlp in enumerate(mlps):
        linears = [m for m in mlp if isinstance(m, nn.Linear)]
        for layer, linear in enumerate(linears[:-1]):
            th.testing.assert_close(ensemble.weights[layer].grad[k], linear.weight.grad.T)
            th.testing.assert_close(ensemble.biases[layer].grad[k, 0], linear.bias.grad)
        th.testing.assert_close(ensemble.out_weight.grad[k], linears[-1].weight.grad)
        th.testing.assert_close(ensemble.out_bias.grad[k], linears[-1].bias.grad)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("dtype", [th.float64, th.float32])
def test_no_grad_path_equals_independent_mlps(
    dtype: th.dtype, threads: int, request: pytest.FixtureRequest
) -> None:
    """The target critic's forward (no autograd, activations in place) with mixed activations."""
    if threads == 2:
        request.getfixturevalue("two_threads")
    th.manual_seed(3)
    ensemble = EnsembleMLP(5, 6, [8, 7, 5], activations=MIXED, diverse_init=True).double()
    mlps = [member_as_mlp(ensemble, k, MIXED[k]) for k in range(5)]
    x = th.randn(10, 6, dtype=th.float64)
    with th.no_grad():
        expected = th.stack([mlp(x).squeeze(-1) for mlp in mlps]).to(dtype)
        out = ensemble.to(dtype)(x.to(dtype))
    assert not out.requires_grad
    th.testing.assert_close(out, expected)


def test_detached_weights_give_input_gradients_only() -> None:
    th.manual_seed(1)
    ensemble = EnsembleMLP(3, 4, [8, 8], activations=[row[:2] for row in MIXED[:3]])
    x = th.randn(5, 4, requires_grad=True)
    ensemble(x).sum().backward()
    full_grad = x.grad.clone()
    ensemble.zero_grad(set_to_none=True)
    x.grad = None
    ensemble(x, detach_weights=True).sum().backward()
    th.testing.assert_close(x.grad, full_grad)
    assert all(p.grad is None for p in ensemble.parameters())


def test_diverse_init_differs_per_member_and_plain_init_is_linear_like() -> None:
    th.manual_seed(2)
    diverse = EnsembleMLP(5, 16, [256, 256], diverse_init=True, init_noise=0.3)
    stds = diverse.weights[1].detach().std(dim=(1, 2))
    assert len(set(stds.round(decimals=4).tolist())) == 5  # each member its own scale
    assert stds.min() < stds.max() * 0.97
    plain = EnsembleMLP(5, 16, [256, 256], diverse_init=False)
    weight = plain.weights[1].detach()
    bound = 1 / 16.0  # 1 / sqrt(fan_in = 256)
    assert weight.abs().max() <= bound
    assert weight.std(dim=(1, 2)).max() == pytest.approx(bound / 3**0.5, rel=0.02)  # uniform's std
    assert not th.equal(weight[0], weight[1])  # independent draws even without diversity


def test_activation_runs_group_consecutive_members() -> None:
    ensemble = EnsembleMLP(5, 3, [4, 4, 4], activations=MIXED)
    assert ensemble.activation_runs(0) == ((0, 2, "relu"), (2, 3, "elu"), (3, 4, "leaky_relu"), (4, 5, "elu"))
    assert ensemble.activation_runs(1) == ((0, 1, "elu"), (1, 3, "relu"), (3, 5, "leaky_relu"))
    assert ensemble.activation_runs(1, start=1, end=4) == ((0, 2, "relu"), (2, 3, "leaky_relu"))
    assert EnsembleMLP(4, 3, [4], activations=None).activation_runs(0) == ()


def test_member_groups_fill_the_threads() -> None:
    assert member_groups(5, 2) == [4, 1]
    assert member_groups(7, 2) == [6, 1]
    assert member_groups(10, 4) == [8, 2]
    assert member_groups(4, 2) == [4]
    assert member_groups(10, 2) == [10]
    assert member_groups(3, 4) == [3]
    assert member_groups(5, 1) == [5]


def test_members_are_grouped_for_cpu_threads_only(two_threads: None) -> None:
    ensemble = EnsembleMLP(5, 3, [4, 4], activations=[row[:2] for row in MIXED])
    assert [size for size, _ in ensemble._plan(th.device("cpu"))] == [4, 1]
    assert [size for size, _ in ensemble._plan(th.device("cuda"))] == [5]
    last_member_runs = ensemble._plan(th.device("cpu"))[1][1]
    assert last_member_runs == [((0, 1, "elu"),), ((0, 1, "leaky_relu"),)]


def test_member_activations_match_the_modules_and_their_gradients() -> None:
    th.manual_seed(2)
    hidden = th.randn(5, 7, 3, dtype=th.float64, requires_grad=True)
    runs = ((0, 2, "elu"), (2, 3, "relu"), (3, 5, "leaky_relu"))
    assert th.autograd.gradcheck(lambda h: MemberActivations.apply(h.clone(), runs), (hidden,))
    out = MemberActivations.apply(hidden.clone(), runs)
    expected = th.cat([nn.ELU()(hidden[:2]), nn.ReLU()(hidden[2:3]), nn.LeakyReLU()(hidden[3:])])
    th.testing.assert_close(out, expected, rtol=0, atol=2e-16)  # ELU as exp(x) - 1, not expm1(x)
    assert th.equal(out[2:], expected[2:])


def test_bad_activations_name_the_allowed_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown activations \['tanh'\]; allowed: relu, leaky_relu, elu"):
        EnsembleMLP(2, 3, [4], activations=[["tanh"], ["relu"]])
    with pytest.raises(ValueError, match=r"must hold 3 lists \(one per member\) of 1 names"):
        EnsembleMLP(3, 3, [4], activations=[["relu"], ["relu"]])


def test_draw_activations_is_seeded_and_uses_all_kinds() -> None:
    first = draw_activations(10, 3, th.Generator().manual_seed(3))
    again = draw_activations(10, 3, th.Generator().manual_seed(3))
    other = draw_activations(10, 3, th.Generator().manual_seed(4))
    assert first == again != other
    assert {name for row in first for name in row} == set(ACTIVATIONS)
    assert len(first) == 10 and all(len(row) == 3 for row in first)


def test_the_activations_load_with_the_weights() -> None:
    source = EnsembleMLP(3, 4, [8, 8], activations=[["elu", "relu"], ["relu", "relu"], ["leaky_relu", "elu"]])
    target = EnsembleMLP(3, 4, [8, 8], activations=[["relu", "relu"]] * 3)
    x = th.randn(6, 4)
    target(x)  # caches its activation runs
    assert source.state_dict()["activation_codes"].tolist() == [[2, 0], [0, 0], [1, 2]]
    target.load_state_dict(source.state_dict())
    assert target.activations == source.activations
    th.testing.assert_close(target(x), source(x))
    linear = EnsembleMLP(3, 4, [], activations=[[]] * 3)
    linear.load_state_dict(EnsembleMLP(3, 4, [], activations=[[]] * 3).state_dict())  # no codes to compare
    corrupted = source.state_dict()
    corrupted["activation_codes"][0, 0] = 7
    with pytest.raises(
        RuntimeError, match=r"activation_codes must be -1 everywhere or indices into \['relu', "
    ):
        target.load_state_dict(corrupted)


@pytest.mark.parametrize("threads", [1, 2])
def test_no_hidden_layer_makes_k_linear_models(threads: int, request: pytest.FixtureRequest) -> None:
    if threads == 2:
        request.getfixturevalue("two_threads")
    th.manual_seed(3)
    ensemble = EnsembleMLP(5, 4, [], activations=[[]] * 5, diverse_init=True).double()
    assert len(ensemble.weights) == 0 and ensemble.out_weight.shape == (5, 1, 4)
    x = th.randn(6, 4, dtype=th.float64)
    expected = th.stack([x @ ensemble.out_weight[k, 0] + ensemble.out_bias[k] for k in range(5)])
    th.testing.assert_close(ensemble(x), expected)
