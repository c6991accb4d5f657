"""``python -m sb3_uacer report RUNS_DIR -o OUT_DIR``: a folder of runs to the paper's figures and tables."""

from __future__ import annotations

import argparse
from pathlib import Path

from sb3_uacer.evaluation.report import Report, report
from sb3_uacer.evaluation.tables import SPREADS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs_dir", type=Path, help="runs_dir/<task>/<method>/seed_<n>/robustness.npz, ...")
    parser.add_argument("-o", "--out-dir", type=Path, default=None, help="default: RUNS_DIR/report")
    parser.add_argument("--methods", nargs="+", default=None, help="methods to show, in this order")
    parser.add_argument(
        "--spread",
        choices=SPREADS,
        default="se",
        help="the tables' ±: standard error over seeds (default, the paper's words) or sample standard "
        "deviation (what the paper's numbers behave like)",
    )
    parser.set_defaults(parser=parser)


def run_command(args: argparse.Namespace) -> Report:
    """Write the report of ``args.runs_dir``; ``args.parser`` reports a bad folder."""
    if not args.runs_dir.is_dir():
        args.parser.error(f"RUNS_DIR {args.runs_dir} is not a folder")
    out_dir = args.out_dir or args.runs_dir / "report"
    try:
        result = report(args.runs_dir, out_dir, methods=args.methods, spread=args.spread)
    except ValueError as error:  # results of different protocols: say which, without a traceback
        args.parser.exit(2, f"error: {error}\n")
    for note in result.notes:
        print(f"note: {note}")
    print(f"wrote {len(result.files)} files to {out_dir} (start with {out_dir / 'report.md'})")
    return result


def main(argv: list[str] | None = None) -> Report:
    parser = argparse.ArgumentParser(prog="python -m sb3_uacer report", description=__doc__)
    add_arguments(parser)
    return run_command(parser.parse_args(argv))


if __name__ == "__main__":
    main()
