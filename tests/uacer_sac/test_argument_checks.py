"""Bad arguments are refused with a message naming them, at construction and on ``load``."""

import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.sac.policies import SACPolicy
from torch import nn

from sb3_uacer import UACERSAC
from sb3_uacer.common.aggregation import MeanStd, Min, QAggregation, make_aggregation
from sb3_uacer.common.torch_layers import EnsembleMLP

TINY = dict(net_arch=[8], n_critics=2)


def make_model(**kwargs) -> UACERSAC:
    kwargs.setdefault("policy_kwargs", TINY)
    return UACERSAC("MlpPolicy", "Pendulum-v1", learning_starts=8, batch_size=8, seed=0, **kwargs)


@pytest.fixture
def saved(tmp_path: Path) -> Path:
    """A tiny UACERSAC saved with diverse critics."""
    make_model().save(tmp_path / "u")
    return tmp_path / "u.zip"


@pytest.mark.parametrize("name", ["learning_rate", "qf_learning_rate", "ent_coef_learning_rate"])
@pytest.mark.parametrize("rate", [math.nan, math.inf, lambda progress_remaining: math.nan])
def test_learning_rates_must_be_finite_at_the_start(name: str, rate: object) -> None:
    start = rate(1.0) if callable(rate) else rate
    with pytest.raises(
        ValueError, match=rf"^{name} must be a finite number >= 0, got {start} at the start of training$"
    ):
        make_model(**{name: rate})


def test_a_rate_left_none_is_checked_and_named_as_learning_rate() -> None:
    with pytest.raises(ValueError, match=r"^learning_rate must be a finite number >= 0, got -0.001 at"):
        make_model(learning_rate=-1e-3)
    with pytest.raises(ValueError, match=r"^qf_learning_rate must be a finite number >= 0, got -0.001 at"):
        make_model(learning_rate=1e-3, qf_learning_rate=-1e-3)
    model = make_model(learning_rate=1e-3, qf_learning_rate=0.0)
    assert (model.qf_lr_schedule(1.0), model.ent_coef_lr_schedule(1.0)) == (0.0, 1e-3)


def test_a_negative_qf_learning_rate_is_refused_at_construction() -> None:
    with pytest.raises(
        ValueError,
        match=r"^qf_learning_rate must be a finite number >= 0, got -0.001 at the start of training$",
    ):
        make_model(qf_learning_rate=-1e-3)


@pytest.mark.parametrize("value", ["no", 1, None])
def test_uniform_warmup_must_be_a_bool(value: object) -> None:
    with pytest.raises(
        ValueError, match=rf"^uniform_warmup must be True or False, got {re.escape(repr(value))}$"
    ):
        make_model(uniform_warmup=value)


@pytest.mark.parametrize("value", [math.nan, 10.5, True, "100", None, -1])
def test_actor_learning_starts_must_be_an_integer_count(value: object) -> None:
    with pytest.raises(
        ValueError, match=rf"^actor_learning_starts must be an integer >= 0, got {re.escape(repr(value))}$"
    ):
        make_model(actor_learning_starts=value)


def test_actor_learning_starts_takes_numpy_integers_as_ints() -> None:
    model = make_model(actor_learning_starts=np.int64(7))
    assert model.actor_learning_starts == 7 and type(model.actor_learning_starts) is int


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (dict(actor_learning_starts=-5), r"actor_learning_starts must be an integer >= 0, got -5"),
        (dict(uniform_warmup="no"), r"uniform_warmup must be True or False, got 'no'"),
        (dict(qf_learning_rate=math.nan), r"qf_learning_rate must be a finite number >= 0, got nan"),
        (
            dict(qf_learning_rate="x"),
            r"qf_learning_rate must be a number or a schedule \(callable\), got 'x'",
        ),
    ],
)
def test_load_checks_its_keyword_overrides(saved: Path, override: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        UACERSAC.load(saved, **override)


NAMES = "constant, linear, mean, min, pessimism-dec, pessimism-inc, pessimism-min, tdu"


@pytest.mark.parametrize("aggregation", [["tdu"], {"name": "tdu"}, None, 3])
def test_aggregation_must_be_a_name_or_an_instance(aggregation: object) -> None:
    message = (
        rf"^aggregation must be a name \(str\) or a QAggregation instance such as Min\(\), "
        rf"got {re.escape(repr(aggregation))}; allowed names: {NAMES}$"
    )
    with pytest.raises(TypeError, match=message):
        make_model(aggregation=aggregation)


@pytest.mark.parametrize(
    ("aggregation", "instance"),
    [(Min, r"Min\(\)"), (MeanStd, r"MeanStd\(\.\.\.\)"), (QAggregation, r"Min\(\)")],
)
def test_an_aggregation_class_is_refused_with_an_instance_to_pass(aggregation: type, instance: str) -> None:
    message = (
        r"^aggregation must be a name \(str\) or a QAggregation instance, got the class "
        rf"{re.escape(repr(aggregation))}: pass an instance, e.g\. {instance}$"
    )
    with pytest.raises(TypeError, match=message):
        make_model(aggregation=aggregation)
    with pytest.raises(TypeError, match=message):
        make_aggregation(aggregation)
    assert make_model(aggregation=Min()).aggregation == Min()


@pytest.mark.parametrize("kwargs", [[0.5], "beta", (), {1: 0.5}])
def test_aggregation_kwargs_must_be_a_mapping(kwargs: object) -> None:
    message = (
        r"^aggregation_kwargs must be a mapping \(dict\) of keyword arguments \(str keys\) or None, "
        rf"got {re.escape(repr(kwargs))}$"
    )
    with pytest.raises(TypeError, match=message):
        make_model(aggregation="constant", aggregation_kwargs=kwargs)


def test_load_checks_the_aggregation_it_is_given(saved: Path) -> None:
    with pytest.raises(TypeError, match=r"^aggregation must be a name \(str\) or a QAggregation instance"):
        UACERSAC.load(saved, aggregation=["tdu"])
    with pytest.raises(
        TypeError, match=r"^aggregation must be a name \(str\) or a QAggregation instance, got the"
    ):
        UACERSAC.load(saved, aggregation=Min)
    with pytest.raises(
        TypeError, match=r"^aggregation_kwargs must be a mapping \(dict\) of keyword arguments"
    ):
        UACERSAC.load(saved, aggregation="constant", aggregation_kwargs=[0.5])


@pytest.mark.parametrize("name", ["qf_learning_rate", "ent_coef_learning_rate"])
@pytest.mark.parametrize("rate", ["x", "fast", True, [1e-3]])
def test_the_other_learning_rates_must_be_numbers_or_schedules(name: str, rate: object) -> None:
    message = rf"^{name} must be a number or a schedule \(callable\), got {re.escape(repr(rate))}$"
    with pytest.raises(ValueError, match=message):
        make_model(**{name: rate})


def test_the_other_learning_rates_take_numpy_numbers_as_floats() -> None:
    model = make_model(qf_learning_rate=np.float32(0.5), ent_coef_learning_rate=np.int64(0))
    assert (model.qf_lr_schedule(1.0), model.ent_coef_lr_schedule(1.0)) == (0.5, 0.0)
    assert type(model.qf_learning_rate) is float and type(model.ent_coef_learning_rate) is float


def test_learning_rate_keeps_sb3s_own_check() -> None:
    """SB3 checks learning_rate (FloatSchedule's assert); UACERSAC leaves it so."""
    with pytest.raises(
        AssertionError, match="The learning rate schedule must be a float or a callable, not x"
    ):
        make_model(learning_rate="x")


def test_load_keeps_a_good_override(saved: Path) -> None:
    assert UACERSAC.load(saved, actor_learning_starts=7).actor_learning_starts == 7


def test_another_algorithms_policy_is_refused_by_name(tmp_path: Path) -> None:
    message = (
        r"^policy must be UACERPolicy or a subclass \('MlpPolicy', 'CnnPolicy', 'MultiInputPolicy'\), "
        r"got stable_baselines3\.sac\.policies\.SACPolicy; a model saved by another algorithm loads with "
        r"that algorithm's load\(\)$"
    )
    with pytest.raises(ValueError, match=message):
        UACERSAC(SACPolicy, "Pendulum-v1")
    SAC("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[8])).save(tmp_path / "sac")
    with pytest.raises(ValueError, match=message):
        UACERSAC.load(tmp_path / "sac.zip")


def test_load_into_uniform_critics_reports_the_diversity(saved: Path) -> None:
    """SB3's ``load`` passes a RuntimeError on (a ValueError sends it to a DQN patch and a KeyError)."""
    uniform = {**TINY, "use_sde": False, "diversity": False}
    with pytest.raises(
        RuntimeError,
        match=r"the saved weights come from an ensemble with one activation per member and layer "
        r"\(diversity=True\), this ensemble has one activation for all members \(diversity=False\): "
        r"build the model with diversity=True to load them",
    ):
        UACERSAC.load(saved, custom_objects={"policy_kwargs": uniform})


@pytest.mark.parametrize("diversity", [True, False])
def test_activation_fn_must_be_a_class(diversity: bool) -> None:
    with pytest.raises(
        ValueError,
        match=r"^activation_fn must be a torch\.nn\.Module class such as th\.nn\.ReLU \(not an instance\), "
        r"got ReLU\(\)$",
    ):
        make_model(policy_kwargs={**TINY, "activation_fn": nn.ReLU(), "diversity": diversity})


@pytest.mark.parametrize(
    ("net_arch", "message"),
    [
        ([0], r"net_arch\[0\] must be an integer >= 1, got 0"),
        ([8, -8], r"net_arch\[1\] must be an integer >= 1, got -8"),
        ([8.0], r"net_arch\[0\] must be an integer >= 1, got 8.0"),
        (dict(pi=[8], qf=[0]), r"net_arch\['qf'\]\[0\] must be an integer >= 1, got 0"),
        (dict(pi=[8, 0], qf=[8]), r"net_arch\['pi'\]\[1\] must be an integer >= 1, got 0"),
    ],
)
def test_hidden_layer_sizes_must_be_positive_integers(net_arch: list | dict, message: str) -> None:
    with pytest.raises(ValueError, match=rf"^{message}$"):
        make_model(policy_kwargs={**TINY, "net_arch": net_arch})


def test_an_init_noise_whose_weights_overflow_is_refused() -> None:
    """The per-member scale exp(init_noise * eps) overflows fp32 beyond eps = 88.7 / init_noise."""
    refusal = r"^init_noise=10000\.0 is too large: a member's initialisation scale exp\(init_noise \* eps\) "
    th.manual_seed(0)
    with pytest.raises(ValueError, match=refusal):
        EnsembleMLP(5, 4, [8, 8], diverse_init=True, init_noise=1e4)
    with pytest.raises(ValueError, match=refusal):
        make_model(policy_kwargs=dict(net_arch=[8, 8], n_critics=5, init_noise=1e4))
    ensemble = EnsembleMLP(5, 4, [8, 8], diverse_init=True, init_noise=1.0)
    assert all(bool(p.isfinite().all()) for p in ensemble.parameters())
