"""Adversarial runs from zoo-style YAML files: build everything, train with the robustness evaluation, resume.

A config file has one entry per task (a name of ``sb3_uacer.envs.TASKS``); each entry::

    method: rarl                # a name of sb3_uacer.adversarial.METHODS
    method_kwargs: {}           # optional: the method's arguments (QARL's performance_lower_bound, ...)
    algo: uacer_sac             # optional: uacer_sac (default) or sac (SB3), for both agents
    label: rarl                 # optional: the run's name in its folder and in reports (default: the file's stem)
    family: rarl                # optional: the group of the K box plots (default: the label)
    n_iterations: 200           # optional (default 200)
    episodes_per_agent: 5       # optional (default 5)
    adversary_first: true       # optional: which agent trains first in an iteration (default true)
    env_kwargs: {}              # optional: the task's arguments (horizon, max_force, bodies, force_axes, ...)
    protagonist: {...}          # keyword arguments of the algorithm (policy_kwargs: a mapping, or the
                                # zoo's string "dict(net_arch=[256], activation_fn=nn.ReLU)")
    adversary: {...}
    evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}   # protocol: physical | reference
                                # n_envs: episodes in lockstep; episode_seeds: fixed | per_sweep
                                # (RobustnessEvalCallback)
    checkpoint_every: 1         # optional: iterations between checkpoints (and after the last)
    log_formats: [csv]          # optional: SB3 logger formats (default csv, and tensorboard where installed)

A run writes ``LOG_FOLDER/<task>/<label>/seed_<n>/``: ``config.json`` (what was used), ``command.txt``,
``robustness.npz``, ``checkpoint/`` (every ``checkpoint_every`` iterations), ``logs/`` (csv and
tensorboard per agent) and the final ``protagonist.zip`` / ``adversary.zip``: the layout
``sb3_uacer.evaluation.report`` reads.
Files are read with ``yaml.safe_load``'s loader (a key given twice in one mapping is refused) and the
zoo's policy_kwargs strings with ``ast``; nothing in a config is evaluated.
"""

from __future__ import annotations

import argparse
import ast
import copy
import inspect
import json
import os
import re
import shlex
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any, cast

import torch as th
import yaml
from stable_baselines3 import SAC

from sb3_uacer.adversarial import METHODS, AdversarialMethod, AdversarialTrainer, CheckpointEveryIterations
from sb3_uacer.adversarial.methods import AgentName, HasPolicyKwargs
from sb3_uacer.adversarial.trainer import LATEST, latest_checkpoint
from sb3_uacer.common.checks import check_count, is_integer, is_number
from sb3_uacer.common.files import exclusive_lock, publish, write_atomic
from sb3_uacer.common.observation_temperature import observation_temperature_kwargs
from sb3_uacer.common.policies import ActorChoicePolicy
from sb3_uacer.config_files import ConfigLoader, find_config, read_yaml
from sb3_uacer.envs import (
    PROTOCOLS,
    TASKS,
    AdversarialEnv,
    AdversaryView,
    OpponentView,
    ProtagonistView,
    make_shared_env,
)
from sb3_uacer.envs.temperature import TemperatureEnv
from sb3_uacer.evaluation import RobustnessEvalCallback
from sb3_uacer.evaluation.worst_case import ADVERSARY_SEED_OFFSET
from sb3_uacer.uacer_sac import UACERSAC

ALGOS: dict[str, type[SAC]] = {"uacer_sac": UACERSAC, "sac": SAC}
KEYS: dict[str, type | tuple[type, ...]] = {
    "method": str,
    "method_kwargs": dict,
    "algo": str,
    "label": str,
    "family": str,
    "n_iterations": int,
    "episodes_per_agent": int,
    "adversary_first": bool,
    "env_kwargs": dict,
    "protagonist": dict,
    "adversary": dict,
    "evaluation": dict,
    "checkpoint_every": int,
    "log_formats": list,
}
LOG_FORMATS = ("csv", "tensorboard", "json", "log", "stdout")
"""SB3's logger formats (``stable_baselines3.common.logger.make_output_format``)."""
EVALUATION_KEYS: dict[str, type | tuple[type, ...]] = {
    "every_iterations": int,
    "n_eval_episodes": int,
    "deterministic": bool,
    "protocol": str,
    "n_envs": int,
    "episode_seeds": str,
}
AGENTS: tuple[AgentName, ...] = ("protagonist", "adversary")
TRAINING_ADVERSARY_SEED_OFFSET = 10_000
"""A run's adversary is seeded with the run's seed plus this, its worst-case attacker with the seed plus
``worst_case.ADVERSARY_SEED_OFFSET``: a run's protagonist, adversary and attacker draw apart."""
AGENT_COUNTS = {"batch_size": 1, "buffer_size": 1, "learning_starts": 0}
"""The agents' integer settings with their least values, which SB3 does not check (a batch of 0 trains
on NaN losses)."""
AGENT_FRACTIONS = ("tau", "gamma")
"""The agents' settings that are numbers in [0, 1] (SB3 checks neither)."""
RUN_ARGUMENTS = ("policy", "env", "seed", "device")
"""The algorithm's arguments that the run sets (``--seed``, ``--device``), not its config."""
TORCH_NN = ("nn", "th.nn", "torch.nn")
"""The spellings of ``torch.nn`` in an ``activation_fn`` (the zoo's ``nn.ReLU``; its ``th`` is torch)."""
ZOO_MAPPING = "a mapping, or the zoo's string of one ('dict(key=value, ...)' or '{...}')"
ZOO_VALUES = (
    "literals (numbers, strings, lists, True, None, ...), dict(key=value, ...) or {...} of them, "
    "and for activation_fn nn.X, th.nn.X or torch.nn.X"
)
DEFAULTS: dict[str, Any] = {
    "method_kwargs": {},
    "algo": "uacer_sac",
    "n_iterations": 200,
    "episodes_per_agent": 5,
    "adversary_first": True,
    "env_kwargs": {},
    "protagonist": {},
    "adversary": {},
    "evaluation": {},
    "checkpoint_every": 1,
}


class ConfigError(ValueError):
    """A config that cannot run, reported with the file, the key and what is allowed."""


class RunInUse(ConfigError):
    """Another process trains this run folder (a second sweep or ``train`` on the same folder)."""


def run_lock_file(folder: Path) -> Path:
    """The lock of a run folder: beside it, so that a run restarted from scratch keeps it."""
    return folder.parent / f".{folder.name}.lock"


@contextmanager
def run_lock(folder: Path) -> Iterator[None]:
    """Hold the run in ``folder`` for this process (nested holds pass), else raise :class:`RunInUse`."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    with ExitStack() as stack:
        try:
            stack.enter_context(exclusive_lock(run_lock_file(folder)))
        except BlockingIOError:
            raise RunInUse(
                f"{folder} is being trained by another process (it holds {run_lock_file(folder)}): "
                "one sweep or train per run folder at a time"
            ) from None
        yield


def _check_types(where: str, entry: dict[str, Any], allowed: dict[str, type | tuple[type, ...]]) -> None:
    for key, value in entry.items():
        if key not in allowed:
            raise ConfigError(f"{where}: unknown key {key!r}; allowed: {', '.join(sorted(allowed))}")
        expected = allowed[key]
        if not isinstance(value, expected) or (isinstance(value, bool) and expected is int):
            name = (
                expected.__name__ if isinstance(expected, type) else " or ".join(t.__name__ for t in expected)
            )
            raise ConfigError(f"{where}: {key} must be {name}, got {value!r}")


class _ParamLoader(ConfigLoader):
    """YAML with YAML 1.2's floats (``1e-3`` is a number, not the string YAML 1.1 makes of it)."""


_ParamLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?|[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)"
        r"|\.[0-9_]+(?:[eE][-+]?[0-9]+)?|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
    ),
    list("-+0123456789."),
)


def param_value(key: str, raw: str, source: str = "-params") -> Any:
    """The value of ``key:raw``: a Python literal as the zoo reads it, else YAML (flow syntax, bare words).

    The zoo evaluates ``raw``; ``ast.literal_eval`` reads the same literals (numbers, strings, lists,
    dicts, tuples, True / False / None) and evaluates nothing else. YAML then takes what is not a
    Python literal (``{net_arch: [8]}``, ``rarl``), with ``1e-3`` read as a number.
    """
    try:
        return ast.literal_eval(raw)
    except (ValueError, TypeError, SyntaxError, MemoryError, RecursionError):
        pass
    try:
        value = yaml.load(raw, Loader=_ParamLoader)  # _ParamLoader is a SafeLoader (ConfigLoader)
    except yaml.YAMLError as error:
        problem = " ".join(str(error).split())
        raise ConfigError(
            f"{source}: {key}: cannot read {raw!r} as a Python literal or as YAML ({problem})"
        ) from None
    _refuse_glued_keys(f"{source}: {key}: {raw!r}", value)
    return value


def _glued_keys(value: Any) -> list[str]:
    """The keys of ``value``'s mappings, at any depth, that YAML read from ``key:value`` without a space."""
    if isinstance(value, dict):
        glued = [key for key, item in value.items() if item is None and isinstance(key, str) and ":" in key]
        return glued + [key for item in value.values() for key in _glued_keys(item)]
    if isinstance(value, list):
        return [key for item in value for key in _glued_keys(item)]
    return []


def _refuse_glued_keys(where: str, value: Any) -> None:
    """Raise if YAML read ``{horizon:30}`` as the key ``horizon:30`` with no value (it needs ``horizon: 30``)."""
    glued = _glued_keys(value)
    if glued:
        raise ConfigError(
            f"{where} reads as the key {glued[0]!r} with no value: YAML needs a space after the colon "
            f"({glued[0].replace(':', ': ', 1)})"
        )


def set_param(config: dict[str, Any], assignment: str, source: str = "-params") -> None:
    """Apply ``key:value`` (``key`` may be dotted, ``protagonist.learning_rate``; value: see ``param_value``)."""
    key, sep, raw = assignment.partition(":")
    if not sep or not key:
        raise ConfigError(f"{source}: expected key:value, got {assignment!r}")
    target = config
    *parents, leaf = key.split(".")
    for parent in parents:
        target = target.setdefault(parent, {})
        if not isinstance(target, dict):
            raise ConfigError(f"{source}: {parent} in {key!r} is not a mapping")
    target[leaf] = param_value(key, raw, source)


def zoo_kwargs(where: str, text: str) -> dict[str, Any]:
    """The zoo's string of keyword arguments, ``"dict(net_arch=[8], activation_fn=nn.Tanh)"`` or
    ``"{'net_arch': [8]}"``, as the mapping it reads as; ``where`` names it in errors.

    The zoo evaluates the string; here ``ast`` reads it, and takes only ``ZOO_VALUES``: an
    ``activation_fn`` name stays text (``"nn.Tanh"``), for ``activation_class``.
    """
    try:
        node = ast.parse(text.strip(), mode="eval").body
    except (SyntaxError, ValueError, MemoryError, RecursionError) as error:
        problem = error.msg if isinstance(error, SyntaxError) else error
        raise ConfigError(f"{where}: cannot read {text!r}: {problem}") from None
    value = _zoo_value(where, node) if isinstance(node, ast.Call | ast.Dict) else None
    if not isinstance(value, dict):
        raise ConfigError(f"{where} must be {ZOO_MAPPING}, got {text!r}")
    return value


def _zoo_value(where: str, node: ast.expr, key: str | None = None) -> Any:
    """The value of ``node`` in a zoo string (see ``zoo_kwargs``); ``key``: the one it is the value of."""
    if key == "activation_fn" and isinstance(node, ast.Name | ast.Attribute):
        return ast.unparse(node)
    if (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Name)
        and node.func.id == "dict"
        and not node.args
        and all(keyword.arg is not None for keyword in node.keywords)
    ):
        items = [(keyword.arg, keyword.value) for keyword in node.keywords]
    elif isinstance(node, ast.Dict) and None not in node.keys:  # None: a ** entry
        names = cast(list[ast.expr], node.keys)
        items = [(_zoo_literal(where, name), value) for name, value in zip(names, node.values, strict=True)]
    else:
        return _zoo_literal(where, node)
    return {name: _zoo_value(f"{where}.{name}", value, name) for name, value in items}


def _zoo_literal(where: str, node: ast.expr) -> Any:
    try:
        return ast.literal_eval(node)
    except (ValueError, TypeError, SyntaxError, MemoryError, RecursionError):
        raise ConfigError(f"{where}: {ast.unparse(node)!r} is not allowed; allowed: {ZOO_VALUES}") from None


def activation_class(spelling: object) -> type[th.nn.Module]:
    """The ``torch.nn`` class that ``spelling`` names: ``nn.X``, ``th.nn.X`` or ``torch.nn.X`` (the zoo's
    ``activation_fn=nn.ReLU``) with ``X`` an ``nn.Module`` class; anything else is a ValueError."""
    module, _, name = str(spelling).rpartition(".")
    activation = getattr(th.nn, name, None) if isinstance(spelling, str) and module in TORCH_NN else None
    if not (isinstance(activation, type) and issubclass(activation, th.nn.Module)):
        raise ValueError(
            "activation_fn must be nn.X, th.nn.X or torch.nn.X with X a torch.nn.Module class "
            f"(nn.ReLU, nn.Tanh, ...), got {spelling!r}"
        )
    return activation


def _read_zoo_strings(where: str, entry: dict[str, Any]) -> None:
    """Each agent's ``policy_kwargs`` that is the zoo's string as the mapping it reads as, in place."""
    for agent in AGENTS:
        settings = entry.get(agent)
        if isinstance(settings, dict) and isinstance(settings.get("policy_kwargs"), str):
            settings["policy_kwargs"] = zoo_kwargs(
                f"{where}: {agent}.policy_kwargs", settings["policy_kwargs"]
            )


def task_name(name: str) -> str:
    """``name`` as a key of ``TASKS``: registered ids (``sb3_uacer/WalkerRun-v0``, also a view's) and
    dm_control-style spellings (``walker-run``, ``cartpole-swingup_sparse``) work too."""
    match = re.fullmatch(r"sb3_uacer/(.+?)(?:-Protagonist|-Adversary)?-v\d+", name)
    if match:
        name = match.group(1)
    folded = {key.lower(): key for key in TASKS}
    return folded.get(name.replace("-", "").replace("_", "").lower(), name)


def check_device(device: str, present: bool = True) -> str:
    """``device`` if it is ``"auto"`` or a torch device (``"cpu"``, ``"cuda:1"``, ...), else a ConfigError.

    With ``present`` a CUDA device must also be one this machine has: SB3 would run on the CPU instead,
    saying nothing (``"auto"`` is the way to take a GPU where there is one).
    """
    if device == "auto":
        return device
    try:
        parsed = th.device(device)
    except (RuntimeError, TypeError):
        raise ConfigError(
            f"device must be 'auto' or a torch device such as 'cpu', 'cuda' or 'cuda:0', got {device!r}"
        ) from None
    if present and parsed.type == "cuda":
        if not th.cuda.is_available():
            raise ConfigError(
                f"device {device!r}: torch sees no CUDA GPU here (torch.cuda.is_available() is False); "
                "use 'cpu', or 'auto' for a GPU where there is one"
            )
        if parsed.index is not None and parsed.index >= th.cuda.device_count():
            raise ConfigError(
                f"device {device!r}: torch sees {th.cuda.device_count()} CUDA GPU(s) here, "
                f"cuda:0 to cuda:{th.cuda.device_count() - 1}"
            )
    return device


def at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = minimum - 1
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text!r}")
        return value

    return parse


def check_output_folder(folder: str | os.PathLike[str]) -> Path:
    """``folder``, where a command will write, checked before any work: a folder, or absent with a folder
    as its nearest existing parent (it can be made), in which a file can be written (a temporary file is
    made there and removed); else a ConfigError naming the path and why. Nothing is left behind."""
    folder = Path(folder)
    existing = next(path for path in (folder, *folder.parents) if path.exists())  # "." or "/" at last
    if not existing.is_dir():
        raise ConfigError(
            f"{folder}: {'not a folder' if existing == folder else f'{existing} is not a folder'}"
        )
    try:
        descriptor, probe = tempfile.mkstemp(dir=existing, prefix=".write-test-")
    except OSError as error:
        where = "it" if existing == folder else existing
        raise ConfigError(f"{folder}: cannot write files in {where}: {error.strerror or error}") from None
    os.close(descriptor)
    os.unlink(probe)
    return folder


def os_error_text(error: OSError) -> str:
    """An OSError as ``<path>: <reason>`` (the paths it names, and the system's words), else its text."""
    if error.filename is None or not error.strerror:
        return str(error)
    paths = f"{error.filename}" + (f" -> {error.filename2}" if error.filename2 is not None else "")
    return f"{paths}: {error.strerror}"


def load_config(path: str | Path, task: str, params: Sequence[str] = ()) -> dict[str, Any]:
    """The entry of ``task`` in ``path`` with defaults filled in and ``params`` applied, checked.

    ``path`` is a file, or one of the shipped configs (``zoo_configs/...``, see ``sb3_uacer.config_files``).
    """
    path = find_config(path)
    task = task_name(task)
    try:
        document = read_yaml(path)
    except OSError as error:
        raise ConfigError(f"{path}: cannot read the config: {os_error_text(error)}") from None
    except yaml.YAMLError as error:
        raise ConfigError(f"{path}: cannot read the config: {error}") from None
    if document is None:
        raise ConfigError(f"{path}: the file is empty; expected a mapping of task names to settings")
    if not isinstance(document, dict):
        raise ConfigError(
            f"{path}: expected a mapping of task names to settings, got {type(document).__name__}"
        )
    if task not in TASKS:
        raise ConfigError(f"{path}: unknown task {task!r}; tasks: {', '.join(TASKS)}")
    if task not in document:
        listed = [key for key in document if key in TASKS]
        raise ConfigError(f"{path}: no entry for task {task!r}; the file has {', '.join(listed)}")
    where = f"{path} [{task}]"
    if not isinstance(document[task], dict):
        kind = type(document[task]).__name__
        raise ConfigError(f"{where}: expected a mapping of settings (method, algo, ...), got {kind}")
    _refuse_glued_keys(where, document[task])
    # one copy per key: YAML anchors share objects between the agents, and one deepcopy keeps them shared
    entry = {key: copy.deepcopy(value) for key, value in {**DEFAULTS, **document[task]}.items()}
    _read_zoo_strings(where, entry)  # each string as a mapping before -params: the next may set a key of it
    for assignment in params:
        set_param(entry, assignment)
        _read_zoo_strings(where, entry)
    if "method" not in entry:
        raise ConfigError(f"{where}: missing key 'method'; allowed: {', '.join(sorted(METHODS))}")
    _check_types(where, entry, KEYS)
    _check_types(f"{where} evaluation", entry["evaluation"], EVALUATION_KEYS)
    for place, values, types in (
        (where, entry, KEYS),
        (f"{where} evaluation", entry["evaluation"], EVALUATION_KEYS),
    ):
        for key, value in values.items():
            if types[key] is int and value < 1:  # every integer key is a count
                raise ConfigError(f"{place}: {key} must be >= 1, got {value}")
    for log_format in entry.get("log_formats", []):
        if log_format not in LOG_FORMATS:
            raise ConfigError(
                f"{where}: log_formats must list formats of {', '.join(LOG_FORMATS)}, got {log_format!r}"
            )
    protocol = entry["evaluation"].get("protocol", "physical")
    if protocol not in PROTOCOLS:
        raise ConfigError(
            f"{where} evaluation: protocol must be one of {', '.join(PROTOCOLS)} "
            f"(see sb3_uacer.envs.perturb), got {protocol!r}"
        )
    if entry["method"] not in METHODS:
        raise ConfigError(
            f"{where}: unknown method {entry['method']!r}; allowed: {', '.join(sorted(METHODS))}"
        )
    if entry["algo"] not in ALGOS:
        raise ConfigError(f"{where}: unknown algo {entry['algo']!r}; allowed: {', '.join(sorted(ALGOS))}")
    entry.setdefault("label", path.stem)  # sac.yml -> sac, qarl_uacer.yml -> qarl_uacer
    for key, use in (("label", "a folder name"), ("family", "usable in a file name")):
        name = entry.get(key, entry["label"])
        if not name or name.startswith(".") or "/" in name or "\\" in name:
            raise ConfigError(
                f"{where}: {key} must be {use} (not empty, no '/' or '\\', not starting "
                f"with '.'), got {name!r}"
            )
    entry["source"] = where
    method = config_method(entry)
    for agent in AGENTS if method.needs_adversary else ("protagonist",):
        _check_agent(entry, method, agent)
    try:
        method.check_settings(task, {agent: entry[agent] for agent in AGENTS})
    except ValueError as error:
        raise ConfigError(f"{where}: {error}") from None
    return entry


def config_method(config: dict[str, Any]) -> AdversarialMethod:
    """``config``'s method built with its ``method_kwargs``, which the method checks; a bad one is a
    ``ConfigError`` that names the config and the key (``load_config`` builds one to check them)."""
    name, kwargs, where = config["method"], config["method_kwargs"], config["source"]
    method = METHODS[name]
    allowed = sorted(inspect.signature(method).parameters)
    unknown = [key for key in kwargs if key not in allowed]
    if unknown:
        raise ConfigError(
            f"{where} method_kwargs: unknown key {unknown[0]!r}; allowed for method {name!r}: "
            f"{', '.join(allowed) or 'none'}"
        )
    try:
        return method(**kwargs)
    except (TypeError, ValueError) as error:
        raise ConfigError(f"{where} method_kwargs: {error}") from None


def _check_agent(config: dict[str, Any], method: HasPolicyKwargs, agent: AgentName) -> None:
    """What can be checked of ``agent``'s settings without building it: the keys (the algorithm's
    arguments), strings where a number belongs, ``activation_fn`` and the policy's keys (where the policy
    names its arguments: SB3's ``SAC`` with ``ActorChoicePolicy`` passes them on, checked when built)."""
    where, algo, settings = config["source"], ALGOS[config["algo"]], config[agent]
    parameters = inspect.signature(algo).parameters
    allowed = sorted(name for name in parameters if name not in RUN_ARGUMENTS and not name.startswith("_"))
    for key, value in settings.items():
        if key not in allowed:
            raise ConfigError(
                f"{where} {agent}: unknown key {key!r}; allowed (arguments of {algo.__name__}): "
                f"{', '.join(allowed)}"
            )
        if isinstance(value, str) and is_number(parameters[key].default):
            raise ConfigError(f"{where}: {agent}.{key} must be a number, got {value!r}")
    _check_agent_values(where, agent, settings)
    policy_kwargs = settings.get("policy_kwargs", {})
    if not isinstance(policy_kwargs, dict):
        raise ConfigError(f"{where}: {agent}.policy_kwargs must be {ZOO_MAPPING}, got {policy_kwargs!r}")
    if "activation_fn" in policy_kwargs:
        try:
            activation_class(policy_kwargs["activation_fn"])
        except ValueError as error:
            raise ConfigError(f"{where}: {agent}.policy_kwargs.{error}") from None
    policy, kwargs = agent_policy(algo, method, agent, settings)
    policy_class = algo.policy_aliases[policy] if isinstance(policy, str) else policy
    arguments = inspect.signature(policy_class).parameters
    if all(argument.kind is not argument.VAR_KEYWORD for argument in arguments.values()):
        allowed = sorted(set(arguments) - {"observation_space", "action_space", "lr_schedule"})
        unknown = [key for key in kwargs["policy_kwargs"] if key not in allowed]
        if unknown:
            raise ConfigError(
                f"{where} {agent}.policy_kwargs: unknown key {unknown[0]!r}; allowed: {', '.join(allowed)}"
            )


def _check_agent_values(where: str, agent: AgentName, settings: dict[str, Any]) -> None:
    """The ranges of the settings SB3 takes unchecked: ``AGENT_COUNTS``, ``AGENT_FRACTIONS`` and
    ``gradient_steps`` (>= 1, or SB3's -1: as many as the rollout's environment steps)."""
    try:
        for key, minimum in AGENT_COUNTS.items():
            if key in settings:
                check_count(f"{agent}.{key}", settings[key], minimum)
    except ValueError as error:
        raise ConfigError(f"{where}: {error}") from None
    steps = settings.get("gradient_steps", 1)
    if not (is_integer(steps) and (steps >= 1 or steps == -1)):
        raise ConfigError(
            f"{where}: {agent}.gradient_steps must be an integer >= 1, or -1 (as many as the rollout's "
            f"steps), got {steps!r}"
        )
    for key in AGENT_FRACTIONS:
        value = settings.get(key, 0.0)
        if not (is_number(value) and 0 <= value <= 1):
            raise ConfigError(f"{where}: {agent}.{key} must be a number in [0, 1], got {value!r}")


def task_env(task: str, config: dict[str, Any]) -> Callable[[], AdversarialEnv]:
    """A factory of the run's shared env: QARL's carries the temperature in the observation (0 unless scheduled).

    An ``env_kwargs`` the task refuses is a ``ConfigError`` that names the config.
    """

    def make() -> AdversarialEnv:
        try:
            env = make_shared_env(task, **config["env_kwargs"])
        except (TypeError, ValueError) as error:
            raise ConfigError(
                f"{config.get('source', 'config')}: env_kwargs {config['env_kwargs']}: {error}"
            ) from None
        return TemperatureEnv(env) if config["method"] == "qarl" else env

    return make


RESUMABLE_CHANGES = ("n_iterations", "checkpoint_every", "log_formats")
"""The config keys a resumed run may change: the budget, the checkpoint spacing and the log formats."""


def _flat(value: Any, prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` as ``{"a.b": 1}`` (an empty mapping stays a value)."""
    if isinstance(value, dict) and value:
        return {
            key: item for name, sub in value.items() for key, item in _flat(sub, f"{prefix}{name}.").items()
        }
    return {prefix.removesuffix("."): value}


def changed_settings(saved: dict[str, Any], config: dict[str, Any]) -> list[str]:
    """What ``config`` changes of a run's ``saved`` config (its ``config.json``), as ``key: old -> new``.

    A key the saved config lacks counts only if its value is not the default (older versions did not
    write every default), or, for a method option added since, not the value such runs used (the
    method's ``legacy_kwargs``); ``RESUMABLE_CHANGES`` and ``source`` (the path the config was named
    by) are left out.
    """
    old, new = _flat(saved), _flat(json.loads(json.dumps(config, default=str)))
    defaults = _flat(json.loads(json.dumps(DEFAULTS)))
    method = METHODS.get(saved.get("method", ""))
    legacy = {
        f"method_kwargs.{key}": value for key, value in (method.legacy_kwargs if method else {}).items()
    }
    changes = []
    for key in sorted(old.keys() | new.keys()):
        if key.split(".")[0] in (*RESUMABLE_CHANGES, "source"):
            continue
        before, after = old.get(key, legacy.get(key, "(not set)")), new.get(key, "(not set)")
        if before != after and not (key not in old and key not in legacy and after == defaults.get(key)):
            changes.append(f"{key}: {before!r} -> {after!r}")
    return changes


def run_folder(log_folder: str | Path, task: str, config: dict[str, Any], seed: int) -> Path:
    """``log_folder/<task>/<label>/seed_<seed>``; a seed that is not an integer >= 0 is a ConfigError."""
    if not is_integer(seed) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0 (it names the run's folder: seed_<n>), got {seed!r}")
    return Path(log_folder) / task / config["label"] / f"seed_{seed}"


def _callbacks(task: str, config: dict[str, Any], folder: Path, seed: int) -> list:
    evaluation = {"every_iterations": 5, "n_eval_episodes": 1, "deterministic": False, **config["evaluation"]}
    if evaluation.get("episode_seeds") == "per_sweep":  # each run its own episodes ("fixed": seed 0 for all)
        evaluation["seed"] = seed
    eval_env = ProtagonistView(task_env(task, config))
    try:  # a resumed run's record holds another protocol
        robustness = RobustnessEvalCallback(
            eval_env, grid=task, record_path=folder / "robustness.npz", **evaluation
        )
    except ValueError as error:
        raise ConfigError(f"{config['source']} evaluation: {error}") from None
    return [
        robustness,
        CheckpointEveryIterations(str(folder / "checkpoint"), every=config["checkpoint_every"]),
    ]


def agent_policy(
    algo: type, method: HasPolicyKwargs, agent: AgentName, settings: dict[str, Any]
) -> tuple[str | type, dict[str, Any]]:
    """The policy and keyword arguments of ``agent``: its settings plus what ``method`` needs of its policy.

    SB3's ``SAC`` gets ``ActorChoicePolicy`` when the actor differs from SAC's, and ``ent_coef:
    observation`` (QARL's adversary) becomes its equivalent there: ``ObservationTemperatureActor``
    with the coefficient fixed at 1, the mechanism ``UACERSAC`` uses for the same setting.
    """
    settings = copy.deepcopy(settings)
    policy_kwargs = {**method.policy_kwargs(agent), **settings.pop("policy_kwargs", {})}
    if isinstance(policy_kwargs.get("activation_fn"), str):  # a config's nn.Tanh
        policy_kwargs["activation_fn"] = activation_class(policy_kwargs["activation_fn"])
    if algo is SAC and settings.get("ent_coef") == "observation":
        settings["ent_coef"] = 1.0
        policy_kwargs = observation_temperature_kwargs(policy_kwargs)
    policy: str | type = "MlpPolicy"
    if algo is SAC and any(key.startswith("actor_") for key in policy_kwargs):
        policy = ActorChoicePolicy
    return policy, {**settings, "policy_kwargs": policy_kwargs}


def algo_path(config: dict[str, Any]) -> str:
    """The ``module:qualname`` of the run's algorithm class."""
    algo = ALGOS[config["algo"]]
    return f"{algo.__module__}:{algo.__qualname__}"


def worst_case_adversary_settings(config: dict[str, Any]) -> dict[str, Any]:
    """The ``run`` attacker's settings (see ``worst_case_adversary``), as ``worst_case.json`` records them."""
    settings = dict(config["adversary"])
    if settings.get("ent_coef") == "observation":
        settings["ent_coef"] = config["protagonist"].get("ent_coef", "auto")
    return settings


def worst_case_adversary(
    config: dict[str, Any], seed: int, device: str = "auto"
) -> Callable[[AdversaryView], Any]:
    """The ``run`` worst-case attacker (the command's ``--adversary run``): a fresh agent with the run's
    adversary settings, so it differs between methods; the default attacker is the same for all
    (``sb3_uacer.evaluation.worst_case.default_adversary``).

    Its entropy temperature is learned as the protagonist's is (QARL's per-episode temperature is part
    of QARL's training, not of the worst case, where the appended temperature is 0).
    """
    algo = ALGOS[config["algo"]]
    settings = worst_case_adversary_settings(config)

    def make(env: AdversaryView) -> Any:
        policy, kwargs = agent_policy(algo, AdversarialMethod, "adversary", settings)
        return algo(policy, env, seed=seed + ADVERSARY_SEED_OFFSET, device=device, **kwargs)

    return make


def _make_agent(
    config: dict[str, Any],
    algo: type,
    method: HasPolicyKwargs,
    agent: AgentName,
    env: OpponentView,
    seed: int,
    device: str,
) -> Any:
    """``agent``'s model; a setting it refuses is a ``ConfigError`` that names the agent."""
    policy, settings = agent_policy(algo, method, agent, config[agent])
    try:
        return algo(policy, env, seed=seed, device=device, **settings)
    except (TypeError, ValueError, AssertionError) as error:  # SB3 checks some settings with assert
        raise ConfigError(f"{config['source']}: bad {agent} settings: {error}") from None


def build_trainer(
    config: dict[str, Any],
    task: str,
    seed: int = 0,
    device: str = "auto",
    config_path: str | Path = "config",
    **options: Any,
) -> AdversarialTrainer:
    """The two models on their views and the trainer, as ``config`` (from ``load_config``) says."""
    algo = ALGOS[config["algo"]]
    method = config_method(config)
    protagonist = _make_agent(
        config, algo, method, "protagonist", ProtagonistView(task_env(task, config)), seed, device
    )
    adversary = None
    if method.needs_adversary:
        adversary_env = AdversaryView(task_env(task, config))
        adversary = _make_agent(
            config, algo, method, "adversary", adversary_env, seed + TRAINING_ADVERSARY_SEED_OFFSET, device
        )
    return AdversarialTrainer(
        protagonist,
        adversary,
        method=method,
        n_iterations=config["n_iterations"],
        episodes_per_agent=config["episodes_per_agent"],
        adversary_first=config["adversary_first"],
        seed=seed,
        **options,
    )


def _checkpoint_at(root: Path, iteration: int) -> Path | None:
    """The newest checkpoint folder in ``root`` if it holds ``iteration``'s models, else None."""
    try:
        folder, state = latest_checkpoint(root)
    except (OSError, ValueError):
        return None
    return folder if state.get("iteration") == iteration else None


def _linked(source: Path, link: Path) -> bool:
    """Hard-link ``source`` as ``link``: the final models are the last checkpoint's files, not a second
    copy (~26 MB for a paper run of two K = 5 agents, 12.9 MB per zip: benchmarks/checkpoint_cost.md);
    False where the filesystem has no hard links."""
    try:
        os.link(source, link)
    except OSError:
        return False
    return True


def train(
    config_path: str | Path,
    task: str,
    seed: int = 0,
    n_iterations: int | None = None,
    log_folder: str | Path = "logs",
    device: str = "auto",
    params: Sequence[str] = (),
    resume: bool = False,
    progress_bar: bool = True,
) -> tuple[AdversarialTrainer, Path]:
    """Build (or resume) the run of ``task`` in ``config_path`` and train it; returns the trainer and folder."""
    task = task_name(task)
    check_device(device)  # a CUDA device that is not here: SB3 would train on the CPU, silently
    config = load_config(config_path, task, list(params))
    if n_iterations is not None:
        config["n_iterations"] = n_iterations
    folder = check_output_folder(run_folder(log_folder, task, config, seed))
    checkpoint = folder / "checkpoint"
    callbacks = _callbacks(task, config, folder, seed)
    options: dict[str, Any] = dict(callbacks=callbacks, log_folder=folder / "logs", progress_bar=progress_bar)
    if "log_formats" in config:  # else the trainer's default (a resume: the run's own)
        options["log_formats"] = config["log_formats"]
    with ExitStack() as held:  # the run's lock, once nothing is refused: a second train or sweep fails
        if resume:
            if not (checkpoint / LATEST).is_file():
                kept = (folder / "robustness.npz").is_file() or (folder / "protagonist.zip").is_file()
                raise ConfigError(
                    f"--resume: no checkpoint in {checkpoint}"
                    + (f"; {folder} holds results of a run that cannot continue without it" if kept else "")
                )
            saved = folder / "config.json"
            changes = (
                changed_settings(json.loads(saved.read_text())["config"], config) if saved.is_file() else []
            )
            if changes:
                raise ConfigError(
                    f"--resume: {config['source']} differs from the run's own config ({saved}): "
                    f"{'; '.join(changes)}. Resume with the run's settings (--params key:value sets one; "
                    f"only {', '.join(RESUMABLE_CHANGES)} may change), or start another --seed"
                )
            held.enter_context(run_lock(folder))
            trainer = AdversarialTrainer.load(
                checkpoint, env=task_env(task, config), device=device, **options
            )
            trainer.n_iterations = config["n_iterations"]
        else:
            if checkpoint.exists() or (folder / "robustness.npz").exists():
                raise ConfigError(
                    f"{folder} already holds a run: pass --resume to continue it, or another --seed"
                )
            trainer = build_trainer(config, task, seed, device, **options)
            held.enter_context(run_lock(folder))
            folder.mkdir(parents=True, exist_ok=True)
        n_critics = getattr(getattr(trainer.protagonist, "critic", None), "n_critics", None)
        meta = {
            "method": config["label"],
            "family": config.get("family", config["label"]),
            "task": task,
            "seed": seed,
            "n_critics": n_critics,
            "config": config,
        }
        write_atomic(folder / "config.json", json.dumps(meta, indent=2, default=str))  # a resume reads it
        with (folder / "command.txt").open("a") as handle:
            handle.write(shlex.join(["python", "-m", "sb3_uacer", *sys.argv[1:]]) + "\n")
        with trainer:
            trainer.learn()
        last = _checkpoint_at(checkpoint, trainer.iteration)
        for agent, model in trainer.models.items():  # whole or not at all: a finished run is one with both
            partial = folder / f".{agent}.partial.zip"
            partial.unlink(missing_ok=True)  # left by a kill
            if last is None or not _linked(last / f"{agent}.zip", partial):
                model.save(partial)
            publish(partial, folder / f"{agent}.zip")
    return trainer, folder
