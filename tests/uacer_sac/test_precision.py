"""precision='bf16': bf16 hidden-layer matmuls, everything reduced or compared in fp32, refused without hardware."""

import json
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from torch import nn
from torch.overrides import TorchFunctionMode

from sb3_uacer import UACERSAC, AdversarialTrainer, experiment
from sb3_uacer.adversarial import CheckpointEveryIterations, IterationCallback
from sb3_uacer.common import precision
from sb3_uacer.common.torch_layers import EnsembleMLP, MixedPrecisionSequential

MIXED = [["relu", "elu"], ["elu", "leaky_relu"], ["leaky_relu", "relu"], ["elu", "elu"], ["relu", "relu"]]
NO_BF16 = precision.bf16_unsupported_reason("cpu")


@pytest.fixture
def bf16_cpu(monkeypatch: pytest.MonkeyPatch) -> None:
    """Let ``precision="bf16"`` run on a CPU without native bf16 (torch then emulates the matmuls).

    The package refuses emulated bf16 because it is slower than fp32; these tests check what it
    computes, not how fast, so they run on every CI machine instead of skipping.
    """
    if NO_BF16 is not None:
        monkeypatch.setattr(precision, "bf16_unsupported_reason", lambda device="cpu": None)


def make_model(**kwargs: Any) -> UACERSAC:
    return UACERSAC(
        "MlpPolicy",
        "Pendulum-v1",
        learning_starts=32,
        batch_size=32,
        seed=0,
        policy_kwargs=dict(net_arch=[32, 32], n_critics=3),
        **kwargs,
    )


@pytest.mark.parametrize("activations", [MIXED, None])
def test_bf16_ensemble_follows_fp32_within_bf16_rounding(activations: list[list[str]] | None) -> None:
    """bf16 keeps 8 bits of mantissa: outputs and gradients agree with fp32 to about 1-2%."""
    th.manual_seed(0)
    fp32 = EnsembleMLP(5, 6, [64, 64], activations=activations, diverse_init=True)
    bf16 = EnsembleMLP(5, 6, [64, 64], activations=activations, diverse_init=True, compute_dtype=th.bfloat16)
    bf16.load_state_dict(fp32.state_dict())
    x = th.randn(128, 6)
    out32, out16 = fp32(x), bf16(x)
    assert out16.dtype == th.float32 and out16.shape == (5, 128)
    scale = out32.abs().max()
    assert (out16 - out32).abs().max() < 0.02 * scale
    assert (out16 - out32).abs().max() > 0  # it did compute in bf16
    out32.square().sum().backward()
    out16.square().sum().backward()
    for p32, p16 in zip(fp32.parameters(), bf16.parameters(), strict=True):
        assert p16.grad is not None and p16.grad.dtype == th.float32 and p16.dtype == th.float32
        assert (p16.grad - p32.grad).norm() < 0.03 * p32.grad.norm()


def test_bf16_ensemble_detached_and_no_grad_paths() -> None:
    th.manual_seed(1)
    ensemble = EnsembleMLP(5, 4, [16, 16], activations=MIXED, compute_dtype=th.bfloat16)
    x = th.randn(8, 4, requires_grad=True)
    with_grad = ensemble(x, detach_weights=True)
    with th.no_grad():
        without = ensemble(x)
    th.testing.assert_close(with_grad.detach(), without, rtol=0, atol=0)
    with_grad.sum().backward()
    assert x.grad is not None and x.grad.dtype == th.float32
    assert all(p.grad is None for p in ensemble.parameters())


def test_mixed_precision_mlp_is_bf16_while_training_and_exact_in_eval() -> None:
    th.manual_seed(2)
    plain = nn.Sequential(nn.Linear(3, 32), nn.ReLU(), nn.Linear(32, 32), nn.ReLU())
    mixed = MixedPrecisionSequential(*plain, compute_dtype=th.bfloat16)
    assert list(mixed.state_dict()) == list(plain.state_dict())  # saved weights load into either
    x = th.randn(16, 3)
    mixed.eval()
    assert th.equal(mixed(x), plain(x))
    mixed.train()
    out = mixed(x)
    assert out.dtype == th.float32 and not th.equal(out, plain(x))
    th.testing.assert_close(out, plain(x), rtol=0.02, atol=0.02)


def test_precision_names_and_missing_hardware_are_clear_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ValueError, match=r"unknown precision 'fp16'; allowed: fp32, bf16"):
        make_model(precision="fp16")
    monkeypatch.setattr(th.cpu, "_is_amx_tile_supported", lambda: False)
    monkeypatch.setattr(th.cpu, "_is_avx512_bf16_supported", lambda: False)
    assert not precision.bf16_supported("cpu")
    with pytest.raises(ValueError, match=r"neither AMX \(lscpu flag amx_bf16\) nor AVX512-BF16"):
        make_model(precision="bf16")
    assert make_model(precision="fp32").precision == "fp32"


def fake_cuda(monkeypatch: pytest.MonkeyPatch, available: bool, native_bf16: bool) -> list[object]:
    """Make torch report a CUDA device (named "Fake GPU") with or without native bf16; returns the
    devices ``get_device_name`` was asked about. Its bf16 is emulated when not native."""
    named: list[object] = []
    monkeypatch.setattr(th.cuda, "is_available", lambda: available)
    monkeypatch.setattr(
        th.cuda, "is_bf16_supported", lambda including_emulation=True: native_bf16 or including_emulation
    )
    monkeypatch.setattr(th.cuda, "get_device_name", lambda device=None: named.append(device) or "Fake GPU")
    return named


def test_bf16_on_cuda_needs_a_gpu_with_native_bf16(monkeypatch: pytest.MonkeyPatch) -> None:
    """The CUDA side of ``bf16_unsupported_reason``, run without a GPU (tests/test_cuda.py needs one)."""
    fake_cuda(monkeypatch, available=False, native_bf16=True)
    assert precision.bf16_unsupported_reason("cuda") == "CUDA is not available"
    assert not precision.bf16_supported("cuda")

    named = fake_cuda(monkeypatch, available=True, native_bf16=False)  # bf16 only emulated
    assert precision.bf16_unsupported_reason("cuda:1") == (
        "the GPU Fake GPU has no native bf16 (needs compute capability >= 8.0)"
    )
    assert named == [th.device("cuda:1")]
    with pytest.raises(ValueError) as refused:
        precision.compute_dtype("bf16", "cuda")
    assert str(refused.value) == (
        "precision='bf16' needs native bf16 matmuls: the GPU Fake GPU has no native bf16 "
        "(needs compute capability >= 8.0); use precision='fp32'"
    )

    fake_cuda(monkeypatch, available=True, native_bf16=True)
    assert precision.bf16_unsupported_reason("cuda") is None
    assert precision.bf16_supported(th.device("cuda:0"))
    assert precision.compute_dtype("bf16", "cuda") == th.bfloat16

    for device in ("mps", "meta"):  # neither a CPU nor a CUDA GPU, whatever CUDA says
        assert precision.bf16_unsupported_reason(device) == (
            f"bf16 is supported here only on CPUs and CUDA GPUs, got device {device}"
        )


def test_bf16_on_cuda_is_refused_by_the_model_with_the_reason(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(th.cpu, "_is_amx_tile_supported", lambda: False)
    monkeypatch.setattr(th.cpu, "_is_avx512_bf16_supported", lambda: False)
    cpu_reason = (
        "this CPU has neither AMX (lscpu flag amx_bf16) nor AVX512-BF16 (avx512_bf16), so bf16 "
        "matmuls would be emulated and slower than fp32"
    )
    # the suite hides CUDA (tests/conftest.py), so SB3 puts device="cuda" on the CPU, as on a machine
    # without a GPU: the refusal then names the CPU
    with pytest.raises(ValueError) as refused:
        make_model(precision="bf16", device="cuda")
    assert (
        str(refused.value)
        == f"precision='bf16' needs native bf16 matmuls: {cpu_reason}; use precision='fp32'"
    )

    fake_cuda(monkeypatch, available=True, native_bf16=False)  # refused before anything goes to the GPU
    with pytest.raises(ValueError) as refused:
        make_model(precision="bf16", device="cuda")
    assert str(refused.value) == (
        "precision='bf16' needs native bf16 matmuls: the GPU Fake GPU has no native bf16 "
        "(needs compute capability >= 8.0); use precision='fp32'"
    )


def test_fp32_default_computes_everything_in_fp32() -> None:
    model = make_model()
    assert model.precision == "fp32" and model.critic.q_networks.compute_dtype is None
    assert type(model.actor.latent_pi) is nn.Sequential  # SB3's own actor, untouched


class DtypeRecorder(TorchFunctionMode):
    """The torch functions that returned a bf16 tensor, by name."""

    def __init__(self) -> None:
        super().__init__()
        self.bf16: set[str] = set()

    def __torch_function__(self, func: Any, types: Any, args: Any = (), kwargs: Any = None) -> Any:
        out = func(*args, **(kwargs or {}))
        if isinstance(out, th.Tensor) and out.dtype == th.bfloat16:
            self.bf16.add(getattr(func, "__name__", str(func)))
        return out


# Casts, the hidden layers' matmuls and activations (and the views the ensemble takes of them):
# nothing that reduces, compares or enters a loss.
HIDDEN_LAYER_OPS = {
    "to", "expand", "split", "baddbmm", "linear", "relu", "relu_", "leaky_relu_", "clamp_max", "clamp_min_", "copy_",
    "add_", "__getitem__", "apply", "detach",
}  # fmt: skip


@pytest.mark.usefixtures("bf16_cpu")
def test_bf16_only_in_the_hidden_layers_and_fp32_everywhere_else() -> None:
    model = make_model(precision="bf16")
    model.learn(64)
    assert model.critic.q_networks.compute_dtype == th.bfloat16
    assert model.critic_target.q_networks.compute_dtype == th.bfloat16
    assert model.actor.latent_pi.compute_dtype == th.bfloat16
    outputs: dict[str, th.dtype] = {}

    def record(name: str) -> Any:
        return lambda module, args, out: outputs.__setitem__(name, out.dtype)

    model.critic.register_forward_hook(record("critic"))
    model.critic_target.register_forward_hook(record("critic_target"))
    model.actor.mu.register_forward_hook(record("mu"))
    model.actor.log_std.register_forward_hook(record("log_std"))
    recorder = DtypeRecorder()
    with recorder:
        model.train(2, 32)
    assert outputs == dict.fromkeys(["critic", "critic_target", "mu", "log_std"], th.float32)
    assert recorder.bf16 and recorder.bf16 <= HIDDEN_LAYER_OPS, recorder.bf16 - HIDDEN_LAYER_OPS
    params = [*model.policy.parameters(), model.log_ent_coef]
    assert all(p.dtype == th.float32 for p in params)
    states = [s for opt in (model.actor.optimizer, model.critic.optimizer) for s in opt.state.values()]
    assert states and all(v.dtype == th.float32 for s in states for v in s.values() if v.dim())
    model._record_train_stats()
    logged = model.logger.name_to_value
    assert all(np.isfinite(logged[f"train/{name}"]) for name in ("critic_loss", "q_target_std", "ent_coef"))
    assert logged["train/q_target_std"] > 0


@pytest.mark.usefixtures("bf16_cpu")
def test_bf16_is_saved_overridable_on_load_and_keeps_learning(tmp_path: Path) -> None:
    model = make_model(precision="bf16")
    model.learn(64)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffer")
    loaded = UACERSAC.load(tmp_path / "model", env=gym.make("Pendulum-v1"))
    loaded.load_replay_buffer(tmp_path / "buffer")
    assert loaded.precision == "bf16" and loaded.actor.latent_pi.compute_dtype == th.bfloat16
    obs = np.zeros((1, 3), dtype=np.float32)
    assert np.array_equal(
        loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )
    loaded.learn(32, reset_num_timesteps=False)
    assert loaded.num_timesteps == 96 and loaded._n_updates > model._n_updates
    as_fp32 = UACERSAC.load(tmp_path / "model", precision="fp32")
    assert as_fp32.critic.q_networks.compute_dtype is None
    for p, q in zip(as_fp32.policy.parameters(), model.policy.parameters(), strict=True):
        assert th.equal(p, q)


class StopAfterTwo(IterationCallback):
    def on_iteration_end(self, trainer: AdversarialTrainer, iteration: int) -> bool:
        return iteration < 2


def bf16_run(n_iterations: int) -> dict[str, Any]:
    """The settings of a tiny RARL run on Pendulum with bf16 UACERSAC agents."""
    agent = {"learning_starts": 15, "batch_size": 8, "precision": "bf16", "policy_kwargs": {"net_arch": [8]}}
    return {
        "method": "rarl",
        "method_kwargs": {},
        "algo": "uacer_sac",
        "n_iterations": n_iterations,
        "episodes_per_agent": 1,
        "adversary_first": True,
        "env_kwargs": {"horizon": 20},
        "protagonist": agent,
        "adversary": agent,
        "source": "test",
    }


@pytest.mark.usefixtures("bf16_cpu")
def test_adversarial_run_with_bf16_agents_resumes_exactly(tmp_path: Path) -> None:
    """CPU bf16 matmuls (oneDNN's, or torch's emulation) are deterministic: a resumed run equals a straight one bit for bit."""
    settings = bf16_run(n_iterations=3)
    straight = experiment.build_trainer(settings, "Pendulum", seed=3, device="cpu")
    straight.learn()
    callbacks = [CheckpointEveryIterations(str(tmp_path)), StopAfterTwo()]
    experiment.build_trainer(settings, "Pendulum", seed=3, device="cpu", callbacks=callbacks).learn()
    resumed = AdversarialTrainer.load(tmp_path, env=experiment.task_env("Pendulum", settings), device="cpu")
    resumed.learn()
    for agent_name, model in straight.models.items():
        other = resumed.models[agent_name]
        assert model.precision == other.precision == "bf16"
        for p, q in zip(model.policy.state_dict().values(), other.policy.state_dict().values(), strict=True):
            assert th.equal(p, q), agent_name


@pytest.mark.parametrize("dtype", [th.float32, th.bfloat16])
def test_elu_without_expm1_is_elu_to_one_rounding(dtype: th.dtype) -> None:
    from sb3_uacer.common.torch_layers import _IN_PLACE

    x = th.linspace(-12, 6, 5001).to(dtype)
    out = _IN_PLACE["elu"](x.clone())
    exact = th.nn.functional.elu(x.double())
    assert out.dtype == dtype
    tolerance = 1.2e-7 if dtype == th.float32 else 2.0**-8  # one rounding: of 1 (fp32), of the result (bf16)
    assert ((out.double() - exact).abs() <= tolerance * exact.abs().clamp_min(1.0)).all()
    assert th.equal(out[x > 0], x[x > 0])


@pytest.mark.usefixtures("bf16_cpu")
def test_the_zoo_and_the_adversarial_cli_take_the_precision(tmp_path: Path) -> None:
    from sb3_uacer.__main__ import main as cli
    from sb3_uacer.zoo.__main__ import main as zoo

    config = Path(__file__).parents[2] / "zoo_configs"
    zoo(
        [
            "train",
            *("--algo", "uacer_sac", "--env", "Pendulum-v1", "-f", str(tmp_path / "zoo"), "--seed", "1"),
            *("--verbose", "0", "--env-kwargs", "max_episode_steps:50", "--eval-freq", "-1"),
            *("-conf", str(config / "uacer_sac.yml"), "-n", "120", "-params", "learning_starts:100"),
            *('policy_kwargs:"dict(n_critics=2, net_arch=[16])"', "precision:'bf16'"),
        ]
    )
    zoo_model = UACERSAC.load(tmp_path / "zoo" / "uacer_sac" / "Pendulum-v1_1" / "Pendulum-v1.zip")
    assert zoo_model.precision == "bf16" and zoo_model.critic.q_networks.compute_dtype == th.bfloat16
    status = cli(
        [
            "train",
            *("--config", str(config / "adversarial" / "rarl_uacer.yml"), "--env", "Pendulum", "--seed", "0"),
            *("-n", "1", "-f", str(tmp_path / "logs")),
            *("-params", "protagonist.precision:bf16", "adversary.precision:bf16", "episodes_per_agent:1"),
            *(
                "protagonist.learning_starts:20",
                "protagonist.batch_size:8",
                "protagonist.policy_kwargs:{net_arch: [8]}",
            ),
            *(
                "adversary.learning_starts:20",
                "adversary.batch_size:8",
                "adversary.policy_kwargs:{net_arch: [8]}",
            ),
            "env_kwargs:{horizon: 30}",
        ]
    )
    assert status == 0
    final = tmp_path / "logs" / "Pendulum" / "rarl_uacer" / "seed_0" / "protagonist.zip"
    assert UACERSAC.load(final).precision == "bf16"


def _saved_as_bf16(model: UACERSAC, path: Path) -> None:
    """``model`` saved as a bf16 model is: the same zip with ``precision`` "bf16" in its data."""
    model.save(path)
    with zipfile.ZipFile(path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    data["precision"] = "bf16"
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)


@pytest.mark.parametrize("stream", [False, True])
def test_a_bf16_model_loads_in_fp32_with_a_warning_where_bf16_cannot_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, stream: bool
) -> None:
    """As SB3 loads a GPU's model on a CPU: the zoo's enjoy, or a laptop, can replay a bf16 run."""
    monkeypatch.setattr(precision, "bf16_unsupported_reason", lambda device="cpu": "no bf16 here")
    model = make_model()
    _saved_as_bf16(model, tmp_path / "model.zip")
    with pytest.warns(UserWarning, match=r"trained with precision='bf16', which this machine cannot run \(no bf16 "
                      r"here\): loaded with precision='fp32', the same weights \(pass precision= to choose\)"):  # fmt: skip
        if stream:
            with (tmp_path / "model.zip").open("rb") as source:
                loaded = UACERSAC.load(source)
        else:
            loaded = UACERSAC.load(tmp_path / "model")  # SB3's path without .zip
    assert loaded.precision == "fp32"
    for mine, theirs in zip(loaded.policy.parameters(), model.policy.parameters(), strict=True):
        assert th.equal(mine, theirs)
    with pytest.raises(ValueError, match=r"^precision='bf16' needs native bf16 matmuls: no bf16 here"):
        UACERSAC.load(tmp_path / "model.zip", precision="bf16")  # asked for: refused as before


def test_a_bf16_run_is_not_resumed_in_fp32(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A single model falls back to fp32 to be used; a run's resume keeps its precision or stops."""
    monkeypatch.setattr(precision, "bf16_unsupported_reason", lambda device="cpu": None)
    settings = bf16_run(n_iterations=1)
    callbacks = [CheckpointEveryIterations(str(tmp_path))]
    experiment.build_trainer(settings, "Pendulum", seed=3, device="cpu", callbacks=callbacks).learn()
    monkeypatch.setattr(precision, "bf16_unsupported_reason", lambda device="cpu": "no bf16 here")
    with pytest.raises(
        ValueError,
        match=r"checkpoint-000001-\w+: the protagonist trained in bf16, and a resumed run keeps its precision, but "
        r"no bf16 here: resume it where bf16 runs natively$",
    ):
        AdversarialTrainer.load(tmp_path, env=experiment.task_env("Pendulum", settings), device="cpu")
