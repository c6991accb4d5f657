"""The Optuna search space of ``uacer_sac`` for the zoo's ``-optimize``: SAC's usual knobs plus UACER's.

The zoo calls a sampler with ``(trial, n_actions, n_envs, additional_args)`` and, to rebuild the
hyperparameters of a stored trial (``--storage ... --study-name ... --trial-id``), a converter with
that trial's raw ``params``. The sampler therefore only draws raw values and leaves the mapping to
UACERSAC keyword arguments to the converter, so both paths give the same model.
"""

from __future__ import annotations

from typing import Any

from sb3_uacer.common.optional import missing_extra

try:
    import optuna
except ModuleNotFoundError as error:
    raise missing_extra(error, "zoo", "sb3_uacer.zoo (the zoo's -optimize search space)") from error

NET_ARCHS: dict[str, list[int]] = {
    "small": [64, 64],
    "medium": [256, 256],
    "big": [400, 300],
    "large": [256, 256, 256],
}
"""Hidden layers of actor and critics; the zoo's SAC names, "large" being the paper's 3 x 256."""

AGGREGATION_CHOICES: tuple[str, ...] = (
    "tdu",
    "mean",
    "constant",
    "linear",
    "min",
    "pessimism-dec",
    "pessimism-inc",
)
"""The paper's aggregations (``pessimism-min`` is ``min`` under another name); only TDU's own
parameters are searched, the others keep their defaults."""


def sample_uacer_sac_params(
    trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict[str, Any]
) -> dict[str, Any]:
    """Draw UACERSAC keyword arguments; ``n_actions``, ``n_envs``, ``additional_args`` are unused.

    They are the zoo's sampler signature: SAC needs no action noise, and HER is not searched here.
    """
    params: dict[str, Any] = {
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 1e-4, 0.03, log=True),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 2e-3, log=True),
        "qf_learning_rate": trial.suggest_float("qf_learning_rate", 1e-5, 2e-3, log=True),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 6, 10),
        "train_freq": trial.suggest_int("train_freq", 1, 10),
        "tau": trial.suggest_float("tau", 1e-3, 0.08, log=True),
        "net_arch": trial.suggest_categorical("net_arch", list(NET_ARCHS)),
        "n_critics": trial.suggest_int("n_critics", 2, 10),
        "diversity": trial.suggest_categorical("diversity", [True, False]),
        "aggregation": trial.suggest_categorical("aggregation", list(AGGREGATION_CHOICES)),
    }
    if params["aggregation"] == "tdu":
        params["beta0"] = trial.suggest_float("beta0", 0.0, 1.0)
        params["decay"] = trial.suggest_float("decay", 0.5, 10.0, log=True)
    hyperparams = convert_uacer_sac_params(params)
    trial.set_user_attr("gamma", hyperparams["gamma"])
    trial.set_user_attr("batch_size", hyperparams["batch_size"])
    if "beta_min" in hyperparams["aggregation_kwargs"]:
        trial.set_user_attr("beta_min", hyperparams["aggregation_kwargs"]["beta_min"])
    return hyperparams


def convert_uacer_sac_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Map the raw values drawn by :func:`sample_uacer_sac_params` to UACERSAC keyword arguments.

    ``gamma = 1 - one_minus_gamma``, ``batch_size = 2 ** batch_size_pow``, one gradient step per
    environment step (``gradient_steps = train_freq``, as the zoo's SAC sampler does), and TDU's
    ``beta_min = 1 - beta0`` so that ``beta(0) = 1``. ``aggregation_kwargs`` is always set: the
    zoo updates the config with these values, and a config's TDU arguments must not reach another
    aggregation.
    """
    aggregation = sampled_params["aggregation"]
    aggregation_kwargs: dict[str, float] = {}
    if aggregation == "tdu":
        beta0 = sampled_params["beta0"]
        aggregation_kwargs = {"beta0": beta0, "beta_min": 1.0 - beta0, "decay": sampled_params["decay"]}
    return {
        "gamma": 1.0 - sampled_params["one_minus_gamma"],
        "learning_rate": sampled_params["learning_rate"],
        "qf_learning_rate": sampled_params["qf_learning_rate"],
        "batch_size": 2 ** sampled_params["batch_size_pow"],
        "train_freq": sampled_params["train_freq"],
        "gradient_steps": sampled_params["train_freq"],
        "tau": sampled_params["tau"],
        "aggregation": aggregation,
        "aggregation_kwargs": aggregation_kwargs,
        "policy_kwargs": {
            "net_arch": list(NET_ARCHS[sampled_params["net_arch"]]),
            "n_critics": sampled_params["n_critics"],
            "diversity": sampled_params["diversity"],
        },
    }
