"""Run the RL Baselines3 Zoo's own ``train``, ``enjoy`` or ``record_video`` script with ``uacer_sac`` registered.

Every option after the script name is the zoo's (``python -m sb3_uacer.zoo train -h``), e.g.::

    python -m sb3_uacer.zoo train --algo uacer_sac --env Pendulum-v1
    python -m sb3_uacer.zoo enjoy --algo uacer_sac --env Pendulum-v1 -f logs --no-render
    python -m sb3_uacer.zoo record_video --algo uacer_sac --env Pendulum-v1 -f logs -n 200

``train --algo uacer_sac`` reads the shipped ``zoo_configs/uacer_sac.yml`` unless ``-conf`` names a
config; ``-conf zoo_configs/...`` names a shipped config from any folder (``sb3_uacer.config_files``).
The options are the zoo's in any of its spellings (``--conf``, ``--conf-file=...``, ``--alg``).

The zoo (rl_zoo3 2.x) builds its evaluation env without a config's ``env_kwargs`` unless they are
also given on the command line, so the dm_control entries (``max_episode_steps: 500``) would evaluate
over dm_control's 1000 steps: ``train`` passes the config entry's ``env_kwargs`` as
``--eval-env-kwargs`` (or those of ``-params env_kwargs:...``, which replace them) unless
``--env-kwargs`` or ``--eval-env-kwargs`` is given.
"""

from __future__ import annotations

import argparse
import runpy
import sys
from collections.abc import Callable, Sequence

import yaml

from sb3_uacer import experiment
from sb3_uacer.common.optional import missing_extra
from sb3_uacer.common.process import tune_process
from sb3_uacer.config_files import find_config

try:
    from rl_zoo3.enjoy import enjoy
    from rl_zoo3.train import train
except ModuleNotFoundError as error:
    raise missing_extra(error, "zoo", "the RL Baselines3 Zoo's scripts (sb3_uacer.zoo)") from error

from sb3_uacer.zoo.registration import ALGO_NAME, register

PROG = "python -m sb3_uacer.zoo"


def record_video() -> None:
    """The zoo's ``record_video`` script, which runs only as a program's main module."""
    runpy.run_module("rl_zoo3.record_video", run_name="__main__", alter_sys=False)


SCRIPTS: dict[str, Callable[[], None]] = {"train": train, "enjoy": enjoy, "record_video": record_video}


def _zoo_options(script: str, options: list[str]) -> list[str]:
    """``options`` with what the zoo needs to run ``uacer_sac`` as its own algorithms.

    ``train --algo uacer_sac`` without ``-conf`` gets the shipped ``uacer_sac.yml`` (the zoo's default,
    ``hyperparams/<algo>.yml`` inside rl_zoo3, has no entry for an algorithm registered from outside):
    put first, so that a ``-conf`` of the user's, in any spelling, comes later and wins, as the last
    value of an option does in argparse. A ``-conf`` file that is not here is the shipped config of
    that name. ``--eval-env-kwargs``: see the module docstring.
    """
    parser = argparse.ArgumentParser(add_help=False)  # prefixes match as in the zoo's own parser
    parser.add_argument("--algo")
    parser.add_argument("--env")
    parser.add_argument("-conf", "--conf-file", dest="conf_file")
    parser.add_argument("--env-kwargs", nargs="+")
    parser.add_argument("--eval-env-kwargs", nargs="+")
    parser.add_argument("-params", "--hyperparams", dest="hyperparams", nargs="+")
    given, _ = parser.parse_known_args(options)
    options = list(options)
    conf = find_config(given.conf_file) if given.conf_file is not None else None
    if conf is not None and str(conf) != given.conf_file:  # the shipped config that it names
        options += ["-conf", str(conf)]
    if script != "train" or given.algo != ALGO_NAME:
        return options
    if conf is None:
        conf = find_config(f"{ALGO_NAME}.yml")
        options = ["-conf", str(conf), *options]
    try:  # a config this cannot read (a tag of the zoo's unsafe loader) is the zoo's to read or refuse
        document = yaml.safe_load(conf.read_text()) if conf.is_file() else None
    except yaml.YAMLError:
        document = None
    entry = document.get(given.env or "CartPole-v1") if isinstance(document, dict) else None
    env_kwargs = entry.get("env_kwargs") if isinstance(entry, dict) else None
    for item in given.hyperparams or ():  # -params env_kwargs:... replaces the config's, for training
        key, _, value = item.partition(":")
        if key == "env_kwargs":
            try:
                env_kwargs = experiment.zoo_kwargs("-params env_kwargs", value)
            except experiment.ConfigError:  # the zoo's to read or refuse
                env_kwargs = None
    if env_kwargs and given.env_kwargs is None and given.eval_env_kwargs is None:
        options += ["--eval-env-kwargs", *(f"{key}:{value!r}" for key, value in env_kwargs.items())]
    return options


def main(argv: Sequence[str] | None = None) -> None:
    """Register ``uacer_sac``, then run the zoo script named first in ``argv`` (default: the command line)."""
    parser = argparse.ArgumentParser(
        prog=PROG, description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("script", choices=list(SCRIPTS), help="the zoo script to run")
    parser.add_argument("options", nargs=argparse.REMAINDER, help="the zoo script's own options")
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0].startswith("-") and argv[0] not in ("-h", "--help"):  # as the zoo's `train.py --algo`
        script = next((arg for arg in argv if arg in SCRIPTS), "train")
        options = list(argv)
        if script in options:
            options.remove(script)
        parser.error(
            f"the zoo script comes first ({' or '.join(SCRIPTS)}): {PROG} {script} {' '.join(options)}"
        )
    args = parser.parse_args(argv)
    try:
        tune_process()
    except ValueError as error:  # a bad SB3_UACER_MALLOC
        parser.exit(2, f"error: {error}\n")
    register()
    # The zoo's scripts read sys.argv themselves; restore it so that in-process callers see no change.
    saved_argv = sys.argv
    sys.argv = [f"{PROG} {args.script}", *_zoo_options(args.script, args.options)]
    try:
        SCRIPTS[args.script]()
    except OSError as error:  # a log folder that is a file, a config that is not there, ...
        parser.exit(2, f"error: {experiment.os_error_text(error)}\n")
    except (ValueError, TypeError) as error:  # what the zoo raises for bad options or hyperparameters
        parser.exit(2, f"error: {' '.join(f'{type(error).__name__}: {error}'.split())}\n")
    finally:
        sys.argv = saved_argv


if __name__ == "__main__":
    main()
