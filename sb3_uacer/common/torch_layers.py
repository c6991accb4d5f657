"""A vectorized ensemble of MLPs: K members evaluated with one batched matmul per layer."""

from __future__ import annotations

import inspect
import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import torch as th
from torch import nn
from torch.nn import functional as F

ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "leaky_relu": nn.LeakyReLU, "elu": nn.ELU}
"""The activations the paper draws from for a diverse ensemble."""


def _elu_(hidden: th.Tensor) -> th.Tensor:
    """ELU (alpha 1) in place, as ``max(x, 0) + (exp(min(x, 0)) - 1)`` on the CPU.

    ``F.elu_`` computes ``expm1``, which torch's CPU kernels do not vectorize: 1.6-1.7x the cost of
    this form in fp32 on a 2-core AMD EPYC with AVX2 (360-395 against 223-229 us for a (2, 256, 256)
    member slice, 1 thread: ``benchmarks/throughput.md``), the largest elementwise cost of a diverse ensemble. ``exp(x) - 1`` differs
    from ``expm1(x)`` by at most one rounding of 1 (6e-8 in fp32). A bf16 input is computed in
    fp32 and rounded once (bf16 elementwise kernels convert on every op; this is faster).
    """
    if not hidden.is_cpu:
        return F.elu_(hidden)
    full = hidden if hidden.dtype in (th.float32, th.float64) else hidden.float()
    negative = th.clamp_max(full, 0.0).exp_().sub_(1.0)
    full.clamp_min_(0.0).add_(negative)
    return hidden if full is hidden else hidden.copy_(full)


_IN_PLACE: dict[str, Callable[[th.Tensor], th.Tensor]] = {
    "relu": th.relu_,
    "leaky_relu": F.leaky_relu_,
    "elu": _elu_,
}
"""Each of ``ACTIVATIONS`` (default slopes) applied in place."""

_BACKWARD_FROM_OUTPUT: dict[str, Callable[[th.Tensor, th.Tensor, th.Tensor], th.Tensor]] = {
    "relu": lambda grad, out, grad_in: th.ops.aten.threshold_backward.grad_input(
        grad, out, 0.0, grad_input=grad_in
    ),
    "leaky_relu": lambda grad, out, grad_in: th.ops.aten.leaky_relu_backward.grad_input(
        grad, out, 0.01, True, grad_input=grad_in
    ),
    "elu": lambda grad, out, grad_in: th.ops.aten.elu_backward.grad_input(
        grad, 1.0, 1.0, 1.0, True, out, grad_input=grad_in
    ),
}
"""Each activation's backward computed from its output, written into ``grad_in``: the kernels
torch's own in-place activations use (ELU's derivative is its output + 1, no second ``exp``)."""

Runs = tuple[tuple[int, int, str], ...]
"""Runs of consecutive members that share an activation: (start, end, name) along dim 0."""


def _activate_runs_in_place(hidden: th.Tensor, runs: Runs) -> th.Tensor:
    for start, end, name in runs:
        _IN_PLACE[name](hidden[start:end])
    return hidden


class ReducedPrecisionOutput(th.autograd.Function):
    """The output layer ``(K, batch, d) -> (K, batch)`` of reduced-precision hidden units, in full precision.

    The product is accumulated in the weights' dtype (fp32: a Q value of -1000 keeps its
    resolution). The backward computes the hidden units' gradient in their own (reduced)
    dtype, the dtype autograd would cast it to anyway, and the weight gradient as one
    reduced-precision matmul, instead of full-size fp32 products and casts.
    """

    @staticmethod
    def forward(ctx: Any, hidden: th.Tensor, weight: th.Tensor, bias: th.Tensor) -> th.Tensor:
        ctx.save_for_backward(hidden, weight)
        return _full_precision_output(hidden, weight, bias)

    @staticmethod
    def backward(ctx: Any, grad: th.Tensor) -> tuple[th.Tensor | None, th.Tensor | None, th.Tensor | None]:
        hidden, weight = ctx.saved_tensors
        low = grad.to(hidden.dtype)
        grad_hidden = grad_weight = grad_bias = None
        if ctx.needs_input_grad[0]:
            grad_hidden = low.unsqueeze(-1) * weight.to(hidden.dtype)
        if ctx.needs_input_grad[1]:
            grad_weight = th.bmm(low.unsqueeze(1), hidden).to(weight.dtype)
        if ctx.needs_input_grad[2]:
            grad_bias = grad.sum(dim=1, keepdim=True)
        return grad_hidden, grad_weight, grad_bias


def _full_precision_output(hidden: th.Tensor, weight: th.Tensor, bias: th.Tensor) -> th.Tensor:
    return th.baddbmm(bias.unsqueeze(-1), hidden.to(weight.dtype), weight.transpose(1, 2)).squeeze(-1)


def _output_layer(hidden: th.Tensor, weight: th.Tensor, bias: th.Tensor) -> th.Tensor:
    """``sum_j hidden_j weight_j + bias`` per member: ``(K, batch, d)``, ``(K, 1, d)``, ``(K, 1)`` -> ``(K, batch)``.

    In the weights' precision. For hidden units in the same precision a multiply-and-sum, which
    made a K = 5 gradient step 2% faster than a one-column matmul on a 2-core AMD EPYC (2 threads,
    an earlier session's measurement, script not kept); the op alone, forward + backward of (5, 256, 256), took 450 against
    1,032 us on the family 25 model 1 AMD EPYC (``benchmarks/throughput.md``, 1 thread).
    """
    if hidden.dtype == weight.dtype:
        return (hidden * weight).sum(dim=-1) + bias
    if th.is_grad_enabled():
        return ReducedPrecisionOutput.apply(hidden, weight, bias)
    return _full_precision_output(hidden, weight, bias)


class MemberActivations(th.autograd.Function):
    """Each run of members gets its own activation, in place on one tensor.

    Autograd cannot record in-place activations of several slices of one tensor (they share one
    version counter), and activating each slice apart and concatenating costs a copy in the
    forward and another in the backward. This function activates the slices in place and
    computes the backward from the output, as torch's in-place ReLU, LeakyReLU and ELU do.
    """

    @staticmethod
    def forward(ctx: Any, hidden: th.Tensor, runs: Runs) -> th.Tensor:
        _activate_runs_in_place(hidden, runs)
        ctx.mark_dirty(hidden)
        ctx.save_for_backward(hidden)
        ctx.runs = runs
        return hidden

    @staticmethod
    def backward(ctx: Any, grad: th.Tensor) -> tuple[th.Tensor, None]:
        (out,) = ctx.saved_tensors
        grad_in = th.empty_like(out)
        for start, end, name in ctx.runs:
            _BACKWARD_FROM_OUTPUT[name](grad[start:end], out[start:end], grad_in[start:end])
        return grad_in, None


def draw_activations(n_members: int, n_layers: int, generator: th.Generator | None = None) -> list[list[str]]:
    """One activation name per hidden layer per member, uniform over ``ACTIVATIONS``."""
    return _decode_activations(th.randint(len(ACTIVATIONS), (n_members, n_layers), generator=generator))


def _decode_activations(codes: th.Tensor) -> list[list[str]]:
    names = list(ACTIVATIONS)
    return [[names[code] for code in row] for row in codes.tolist()]


def _encode_activations(activations: list[list[str]] | None, n_members: int, n_layers: int) -> th.Tensor:
    """``(K, layers)`` indices into ``ACTIVATIONS``; -1 everywhere for one activation for all members."""
    if activations is None:
        return th.full((n_members, n_layers), -1, dtype=th.long)
    names = list(ACTIVATIONS)
    return th.tensor([[names.index(name) for name in row] for row in activations], dtype=th.long).reshape(
        n_members, n_layers
    )


def check_activations(
    activations: Sequence[Sequence[str]], n_members: int, n_layers: int, name: str = "activations"
) -> None:
    """Raise if ``activations`` is not one known name per member and hidden layer."""
    if len(activations) != n_members or any(len(row) != n_layers for row in activations):
        raise ValueError(
            f"{name} must hold {n_members} lists (one per member) of {n_layers} names "
            f"(one per hidden layer), got {activations!r}"
        )
    unknown = sorted({entry for row in activations for entry in row} - set(ACTIVATIONS))
    if unknown:
        raise ValueError(f"unknown {name} {unknown}; allowed: {', '.join(ACTIVATIONS)}")


def member_groups(n_members: int, n_threads: int) -> list[int]:
    """Sizes of the member groups that each get one batched matmul per layer.

    A batched matmul shares its batch (member) dimension out among the threads, so K = 5 on 2
    threads costs like K = 6; the members are split into a multiple of the thread count plus
    the rest, each group a full pass of its own (the members never mix).
    """
    rest = n_members % n_threads
    if n_members <= n_threads or rest == 0:
        return [n_members]
    return [n_members - rest, rest]


class EnsembleMLP(nn.Module):
    """K independent MLPs ``input_dim -> hidden_dims -> 1`` stored as stacked weights.

    No hidden layers (``hidden_dims=[]``, SB3's ``net_arch=[]``) makes K linear models.

    Hidden layer ``l`` holds ``weight_l`` of shape ``(K, in, out)`` and ``bias_l`` of shape
    ``(K, 1, out)``; the forward pass is one batched matmul per layer for all members (per
    group of members, see ``member_groups``). Members may use different activations per layer
    (``activations[k][l]``): consecutive members that share one form a run, activated by one
    kernel call (``MemberActivations``), so the cost grows with the number of runs, not with K.

    :param n_members: K, the number of members
    :param input_dim: size of the (shared) input
    :param hidden_dims: width of each hidden layer (may be empty)
    :param activations: per member, one activation name per hidden layer (see ``ACTIVATIONS``);
        ``None`` uses ``activation_fn`` everywhere
    :param activation_fn: the activation when ``activations`` is ``None``
    :param diverse_init: give each member its own Gaussian initialisation (see ``reset_parameters``)
    :param init_noise: spread of the per-member initialisation scale when ``diverse_init``
    :param compute_dtype: the dtype of the hidden layers' matmuls and activations (e.g. bf16); the
        weights stay in their own dtype and are cast once per forward pass, the output layer
        computes in the weights' dtype. ``None``: the weights' dtype
    """

    def __init__(
        self,
        n_members: int,
        input_dim: int,
        hidden_dims: Sequence[int],
        activations: Sequence[Sequence[str]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        diverse_init: bool = False,
        init_noise: float = 0.1,
        compute_dtype: th.dtype | None = None,
    ) -> None:
        super().__init__()
        if activations is not None:
            check_activations(activations, n_members, len(hidden_dims))
        self.n_members = n_members
        self.diverse_init = diverse_init
        self.init_noise = init_noise
        self.compute_dtype = compute_dtype
        self.activations = None if activations is None else [list(row) for row in activations]
        self.activation_codes: th.Tensor
        self.register_buffer(
            "activation_codes", _encode_activations(self.activations, n_members, len(hidden_dims))
        )
        dims = [input_dim, *hidden_dims]
        self.weights = nn.ParameterList(
            nn.Parameter(th.empty(n_members, d_in, d_out)) for d_in, d_out in itertools.pairwise(dims)
        )
        self.biases = nn.ParameterList(nn.Parameter(th.empty(n_members, 1, d_out)) for d_out in dims[1:])
        self.out_weight = nn.Parameter(th.empty(n_members, 1, dims[-1]))
        self.out_bias = nn.Parameter(th.empty(n_members, 1))
        # One activation for all members (no draw): applied in place, as the matmul output it
        # overwrites is needed by no backward.
        inplace = "inplace" in inspect.signature(activation_fn).parameters
        self.activation = activation_fn(inplace=True) if inplace else activation_fn()
        self._plans: dict[int, list[tuple[int, list[Runs]]]] = {}
        self.reset_parameters()

    @property
    def reduced_precision(self) -> bool:
        """Whether the hidden layers compute in a dtype other than the weights' own."""
        return self.compute_dtype not in (None, self.out_weight.dtype)

    def activation_runs(self, layer: int, start: int = 0, end: int | None = None) -> Runs:
        """The runs of equal activations of members ``start:end`` in one hidden layer."""
        end = self.n_members if end is None else end
        if self.activations is None:
            return ()
        column = [self.activations[m][layer] for m in range(start, end)]
        starts = [i for i in range(len(column)) if i == 0 or column[i] != column[i - 1]]
        return tuple((a, b, column[a]) for a, b in itertools.pairwise([*starts, len(column)]))

    def _plan(self, device: th.device) -> list[tuple[int, list[Runs]]]:
        """Per member group: its size and its activation runs per layer (cached per thread count).

        Groups split the members among CPU threads; on an accelerator all members form one group,
        and so they do for reduced-precision matmuls (oneDNN's bf16 kernels share out each matrix
        among the threads, and a second group would only double the small ops).
        """
        n_threads = th.get_num_threads() if device.type == "cpu" and not self.reduced_precision else 1
        if n_threads not in self._plans:
            plan, start = [], 0
            for size in member_groups(self.n_members, n_threads):
                runs = [
                    self.activation_runs(layer, start, start + size) for layer in range(len(self.weights))
                ]
                plan.append((size, runs))
                start += size
            self._plans[n_threads] = plan
        return self._plans[n_threads]

    def reset_parameters(self) -> None:
        """Initialise every member.

        Without diversity each member is initialised like ``nn.Linear`` (uniform in
        ``+-1/sqrt(fan_in)``), the scheme of SB3's critics. With diversity member k draws all its
        weights and biases from ``N(0, (s_k / sqrt(fan_in))^2)``, its own scale
        ``s_k = exp(init_noise * eps_k)``, ``eps_k ~ N(0, 1)`` per layer: a Gaussian initialisation
        with parameter noise on its scale, so members start on distinct optimisation paths.
        """
        layers = [*zip(self.weights, self.biases, strict=True), (self.out_weight, self.out_bias)]
        with th.no_grad():
            for weight, bias in layers:
                fan_in = weight.shape[1] if weight is not self.out_weight else weight.shape[2]
                base = 1.0 / math.sqrt(fan_in)
                if self.diverse_init:
                    scale = base * th.exp(self.init_noise * th.randn(self.n_members))
                    weight.normal_().mul_(scale.view(-1, *[1] * (weight.dim() - 1)))
                    bias.normal_().mul_(scale.view(-1, *[1] * (bias.dim() - 1)))
                else:
                    weight.uniform_(-base, base)
                    bias.uniform_(-base, base)
        if self.diverse_init and not all(bool(p.isfinite().all()) for p in self.parameters()):
            raise ValueError(
                f"init_noise={self.init_noise!r} is too large: a member's initialisation scale "
                "exp(init_noise * eps) overflowed, so its weights are not finite; use a smaller init_noise "
                "(default 0.1)"
            )

    def _load_from_state_dict(
        self,
        state_dict: dict[str, Any],
        prefix: str,
        local_metadata: dict[str, Any],
        strict: bool,
        missing_keys: list[str],
        unexpected_keys: list[str],
        error_msgs: list[str],
    ) -> None:
        """Load the weights and take their members' activations (``activation_codes``), so that
        weights copied into another ensemble compute what they computed.

        Codes that cannot be taken are refused as torch refuses weights of another shape: in
        ``error_msgs``, which ``load_state_dict`` raises as one RuntimeError (the error SB3's
        ``load`` passes on; it catches a ValueError to try a DQN patch, and fails with a KeyError).
        """
        key = prefix + "activation_codes"
        saved = state_dict.get(key)
        # codes of another shape come with weights of other shapes, which torch reports
        if saved is not None and saved.shape == self.activation_codes.shape and saved.numel():
            shared = bool((saved == -1).all())
            if not shared and not bool(((saved >= 0) & (saved < len(ACTIVATIONS))).all()):
                error_msgs.append(
                    f"{key} must be -1 everywhere or indices into {list(ACTIVATIONS)}, got {saved.tolist()}"
                )
                return
            if shared != (self.activations is None):
                per_member = "one activation per member and layer (diversity=True)"
                one = "one activation for all members (diversity=False)"
                saved_kind, own = (one, per_member) if shared else (per_member, one)
                error_msgs.append(
                    f"the saved weights come from an ensemble with {saved_kind}, this ensemble has {own}: "
                    f"build the model with diversity={not shared} to load them"
                )
                return
        super()._load_from_state_dict(
            state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, error_msgs
        )
        if key in missing_keys:  # saved before the activations were: they come from the policy's kwargs
            missing_keys.remove(key)
        elif self.activations is not None:
            self.activations = _decode_activations(self.activation_codes)
            self._plans.clear()

    def _activate(self, hidden: th.Tensor, runs: Runs) -> th.Tensor:
        """Activate a matmul output in place (no backward needs it, only the activation's output)."""
        if self.activations is None:
            return self.activation(hidden)
        if not th.is_grad_enabled():
            return _activate_runs_in_place(hidden, runs)
        return MemberActivations.apply(hidden, runs)

    def forward(self, x: th.Tensor, detach_weights: bool = False) -> th.Tensor:
        """Evaluate all members on the shared input ``x`` of shape ``(batch, input_dim)``.

        :param detach_weights: compute no weight gradients (gradients still flow to ``x``), as
            for the actor loss, where the critic's weight gradients would be discarded anyway
        :return: the members' outputs, shape ``(K, batch)``
        """
        params = [*self.weights, *self.biases, self.out_weight, self.out_bias]
        if detach_weights:
            params = [p.detach() for p in params]
        n_hidden = len(self.weights)
        if n_hidden and self.reduced_precision:
            # each hidden weight cast once for all members; the output layer stays in full precision
            dtype = self.compute_dtype
            params = [p.to(dtype) for p in params[: 2 * n_hidden]] + params[2 * n_hidden :]
            x = x.to(dtype)
        plan = self._plan(x.device)
        # split, not slicing: the backward of a split is one cat, that of each slice a full-size zero tensor
        sizes = [size for size, _ in plan]
        per_group = [params] if len(plan) == 1 else zip(*(p.split(sizes) for p in params), strict=True)
        outputs = []
        for (size, runs), group in zip(plan, per_group, strict=True):
            weights, biases = group[:n_hidden], group[n_hidden : 2 * n_hidden]
            hidden = x.expand(size, *x.shape)
            for layer in range(n_hidden):
                hidden = self._activate(th.baddbmm(biases[layer], hidden, weights[layer]), runs[layer])
            outputs.append(_output_layer(hidden, group[-2], group[-1]))
        return outputs[0] if len(outputs) == 1 else th.cat(outputs)


class MixedPrecisionSequential(nn.Sequential):
    """An ``nn.Sequential`` MLP whose ``nn.Linear`` layers compute in ``compute_dtype`` while training.

    The weights stay in their own dtype (the optimiser's master copy) and are cast once per
    forward pass; the output is returned in the weights' dtype. In eval mode (rollouts,
    ``predict``: batches of one) it computes in the weights' dtype, since casting the weights
    would cost more than the matmuls save. Same modules and parameter names as the
    ``nn.Sequential`` it is built from, so saved weights load into either.
    """

    def __init__(self, *modules: nn.Module, compute_dtype: th.dtype | None = None) -> None:
        super().__init__(*modules)
        self.compute_dtype = compute_dtype

    def forward(self, x: th.Tensor) -> th.Tensor:
        dtype = self.compute_dtype
        if not self.training or dtype is None or dtype == x.dtype:
            return super().forward(x)
        out_dtype, x = x.dtype, x.to(dtype)
        for module in self:
            if isinstance(module, nn.Linear):
                bias = None if module.bias is None else module.bias.to(dtype)
                x = F.linear(x, module.weight.to(dtype), bias)
            else:
                x = module(x)
        return x.to(out_dtype)
