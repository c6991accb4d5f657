"""Run the RL Baselines3 Zoo's own ``train`` or ``enjoy`` script with ``uacer_sac`` registered.

Every option after the script name is the zoo's (``python -m sb3_uacer.zoo train -h``), e.g.::

    python -m sb3_uacer.zoo train --algo uacer_sac --env Pendulum-v1
    python -m sb3_uacer.zoo enjoy --algo uacer_sac --env Pendulum-v1 -f logs --no-render

``train --algo uacer_sac`` reads the shipped ``zoo_configs/uacer_sac.yml`` unless ``-conf`` names a
config; ``-conf zoo_configs/...`` names a shipped config from any folder (``sb3_uacer.config_files``).
"""

from __future__ import annotations

import argparse
import itertools
import sys
from collections.abc import Callable, Sequence

from sb3_uacer.common.allocator import keep_freed_memory
from sb3_uacer.common.optional import missing_extra
from sb3_uacer.config_files import find_config

try:
    from rl_zoo3.enjoy import enjoy
    from rl_zoo3.train import train
except ModuleNotFoundError as error:
    raise missing_extra(error, "zoo", "sb3_uacer.zoo (the RL Baselines3 Zoo's scripts)") from error

from sb3_uacer.zoo.registration import ALGO_NAME, register

PROG = "python -m sb3_uacer.zoo"
CONFIG_FLAGS = {"-conf", "--conf-file"}
SCRIPTS: dict[str, Callable[[], None]] = {"train": train, "enjoy": enjoy}


def _zoo_options(script: str, options: list[str]) -> list[str]:
    """``options`` with each ``-conf`` file that is not here replaced by the shipped config of that name.

    ``train --algo uacer_sac`` without ``-conf`` gets the shipped ``uacer_sac.yml``: the zoo's default,
    ``hyperparams/<algo>.yml`` inside rl_zoo3, has no entry for an algorithm registered from outside.
    """
    options = list(options)
    for index, option in enumerate(options[:-1]):
        if option in CONFIG_FLAGS:
            options[index + 1] = str(find_config(options[index + 1]))
    values = dict(itertools.pairwise(options)) | dict(
        option.split("=", 1) for option in options if "=" in option
    )
    if script == "train" and values.get("--algo") == ALGO_NAME and not CONFIG_FLAGS & values.keys():
        options += ["-conf", str(find_config(f"{ALGO_NAME}.yml"))]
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
        keep_freed_memory()
    except ValueError as error:  # a bad SB3_UACER_MALLOC
        parser.exit(2, f"error: {error}\n")
    register()
    # The zoo's scripts read sys.argv themselves; restore it so that in-process callers see no change.
    saved_argv = sys.argv
    sys.argv = [f"{PROG} {args.script}", *_zoo_options(args.script, args.options)]
    try:
        SCRIPTS[args.script]()
    finally:
        sys.argv = saved_argv


if __name__ == "__main__":
    main()
