"""Turn a folder of training runs into the paper's robustness figures and tables.

The run folder convention (what the training CLI writes, and :func:`report` reads)::

    runs_dir/
      <task>/                 a task name, e.g. WalkerRun (any label works; it names figures and columns)
        <method>/             the method's label in figures and tables, e.g. UACER, QARL, UACER-K3
          seed_<n>/           one training run; n is an integer
            robustness.npz    the RobustnessEvalCallback record (curves, heat maps, stability, K analysis)
            worst_case.json   optional, from the worst-case evaluation:
                              {"mean_return": float, "std_return": float, "n_episodes": int,
                               "protocol": {...}, "protagonist_zip_members": [...]}  (``WorstCaseProtocol``,
                              and the members of the protagonist.zip it attacked: a result of an
                              earlier protagonist.zip than the folder's is left out; both absent in
                              older files)
            config.json       optional: {"method": str, "task": str, "seed": int, "n_critics": int | null,
                              "family": str, "config": {"n_iterations": int, ...}}; every key is
                              optional

Folder names identify a run (a config.json that disagrees is noted). ``n_critics`` is the ensemble
size K (null for SAC's twin critics); runs of one ``family`` (default: the method label) with at least
two different ``n_critics`` give a K-analysis box plot, e.g. ``UACER-K2`` ... ``UACER-K10`` all with
``"family": "UACER"``.

Written to ``out_dir``: ``curves_<task>``, ``heatmaps_<task>`` and ``k_analysis_<task>_<family>`` (each
``.png`` and ``.pdf``); ``stability``, ``robustness`` (the final robustness number) and ``worst_case``
tables (each ``.md`` and ``.tex``); ``summary.json`` (every number, per task and method); ``report.md``
(the Markdown tables, the figure list and notes). Missing pieces (no worst-case file, one seed, a seed
with too few evaluations, an unreadable file, no matplotlib for the figures) leave a note and skip only
what they affect. Results measured differently are refused, naming the difference: worst-case returns
of different protocols (attacker, M, episodes, deterministic; not the per-run seed), and robustness
records with different episodes per point, action choice, perturbation protocol or episode seeding
(``episode_seeds``: the training-stability metric depends on it) (or, within a task, grid). Sweeps that ran different numbers of episodes in lockstep (``n_envs``) share a table: their noise
and rounding differ, not their distribution.
"""

from __future__ import annotations

import importlib
import json
import math
import os
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from sb3_uacer.common.checks import is_integer
from sb3_uacer.common.files import write_atomic, zip_members
from sb3_uacer.common.registry import check_choice
from sb3_uacer.envs import TASKS
from sb3_uacer.evaluation.metrics import MeanSE, mean_se, training_stability
from sb3_uacer.evaluation.robustness import RobustnessRecord, load_robustness_record
from sb3_uacer.evaluation.tables import SPREADS, Cells, latex_table, markdown_table

RECORD_FILE = "robustness.npz"
WORST_CASE_FILE = "worst_case.json"
PROTAGONIST_FILE = "protagonist.zip"
CONFIG_FILE = "config.json"


@dataclass(frozen=True)
class Run:
    """One ``seed_<n>`` folder: what it holds, read and checked."""

    task: str
    method: str
    seed: int
    path: Path
    record: RobustnessRecord | None
    worst_case_return: float | None
    n_critics: int | None
    family: str
    worst_case_protocol: dict[str, Any] | None = None
    n_iterations: int | None = None


@dataclass
class Report:
    """What :func:`report` wrote, and the notes about what it had to leave out."""

    files: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _read_json(path: Path, notes: list[str]) -> dict[str, Any] | None:
    if not path.exists():
        return None
    try:
        content = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        notes.append(f"{path}: unreadable ({error}); ignored")
        return None
    if not isinstance(content, dict):
        notes.append(f"{path}: not a JSON object; ignored")
        return None
    return content


def _read_run(task: str, method: str, seed: int, path: Path, notes: list[str]) -> Run | None:
    record = None
    if (path / RECORD_FILE).exists():
        try:
            record = load_robustness_record(path / RECORD_FILE)
        except (OSError, ValueError, KeyError) as error:
            notes.append(f"{path / RECORD_FILE}: unreadable ({error}); ignored")
        else:
            if len(record) == 0:
                notes.append(f"{path / RECORD_FILE}: no evaluation yet; ignored")
                record = None
    worst_case = _read_json(path / WORST_CASE_FILE, notes)
    worst_case_return = None
    worst_case_protocol = None
    if worst_case is not None:
        worst_case_protocol = worst_case.get("protocol")
        value = worst_case.get("mean_return")
        attacked = worst_case.get("protagonist_zip_members")
        current = zip_members(path / PROTAGONIST_FILE) if attacked is not None else None
        if current is not None and [list(member) for member in current] != attacked:
            notes.append(
                f"{path / WORST_CASE_FILE}: measured on an earlier {PROTAGONIST_FILE} than the run's (it trained "
                "on since); ignored: run worst-case again"
            )
        elif isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value):
            worst_case_return = float(value)
        else:
            notes.append(f"{path / WORST_CASE_FILE}: no finite mean_return; ignored")
    config = _read_json(path / CONFIG_FILE, notes) or {}
    for key, expected in (("task", task), ("method", method), ("seed", seed)):
        if key in config and config[key] != expected:
            notes.append(
                f"{path / CONFIG_FILE}: {key} {config[key]!r} differs from the folder's {expected!r}"
            )
    n_critics = config.get("n_critics")
    if n_critics is not None and not is_integer(n_critics):
        notes.append(f"{path / CONFIG_FILE}: n_critics {n_critics!r} is not an integer; ignored")
        n_critics = None
    settings = config.get("config")
    n_iterations = settings.get("n_iterations") if isinstance(settings, dict) else None
    if record is None and worst_case_return is None:
        notes.append(f"{path}: no {RECORD_FILE} and no {WORST_CASE_FILE}; skipped")
        return None
    return Run(
        task,
        method,
        seed,
        path,
        record,
        worst_case_return,
        n_critics,
        str(config.get("family", method)),
        worst_case_protocol if worst_case_return is not None else None,
        n_iterations if is_integer(n_iterations) else None,
    )


def load_runs(runs_dir: str | os.PathLike[str]) -> tuple[list[Run], list[str]]:
    """Every run below ``runs_dir`` (layout: the module docstring) and notes on what was skipped."""
    runs_dir = Path(runs_dir)
    if not runs_dir.is_dir():
        raise FileNotFoundError(f"runs folder {runs_dir} does not exist")
    runs: list[Run] = []
    notes: list[str] = []
    for task_dir in sorted(path for path in runs_dir.iterdir() if path.is_dir()):
        for method_dir in sorted(path for path in task_dir.iterdir() if path.is_dir()):
            for seed_dir in sorted(path for path in method_dir.iterdir() if path.is_dir()):
                prefix, _, number = seed_dir.name.partition("_")
                if prefix != "seed" or not number.isdigit() or number != str(int(number)):
                    # seed_01 beside seed_1 would count one seed twice
                    notes.append(f"{seed_dir}: not a seed_<n> folder (n without leading zeros); ignored")
                    continue
                run = _read_run(task_dir.name, method_dir.name, int(number), seed_dir, notes)
                if run is not None:
                    runs.append(run)
    return runs, notes


def _differences(first: dict[str, Any] | None, other: dict[str, Any] | None) -> list[str]:
    """The keys (all but ``seed``) whose values differ between two protocol dicts (``None``: unrecorded)."""
    first, other = first or {}, other or {}
    keys = [key for key in {**first, **other} if key != "seed"]
    return [
        f"{key} {first.get(key)!r} vs {other.get(key)!r}" for key in keys if first.get(key) != other.get(key)
    ]


def _record_protocol(record: RobustnessRecord) -> dict[str, Any]:
    return {
        "n_eval_episodes": record.n_eval_episodes,
        "deterministic": record.deterministic,
        "protocol": record.protocol,
        "episode_seeds": record.episode_seeds,
    }


def check_protocols(runs: list[Run]) -> None:
    """Raise a ``ValueError`` naming two runs and what differs when results of different protocols would
    share a table (see the module docstring)."""
    measured = [run for run in runs if run.worst_case_return is not None]
    for run in measured[1:]:
        differences = _differences(measured[0].worst_case_protocol, run.worst_case_protocol)
        if differences:
            raise ValueError(
                f"worst-case results of different protocols cannot share one table: {measured[0].path} and "
                f"{run.path} differ in {'; '.join(differences)}; rerun `python -m sb3_uacer worst-case` "
                "with the same settings, or report them separately"
            )
    recorded = [(run, run.record) for run in runs if run.record is not None]
    for run, record in recorded[1:]:
        first, first_record = recorded[0]
        differences = _differences(_record_protocol(first_record), _record_protocol(record))
        same_task, same_task_record = next((other, r) for other, r in recorded if other.task == run.task)
        if same_task_record.grid != record.grid:
            differences.append(f"grid {same_task_record.grid} vs {record.grid}")
            first = same_task
        if differences:
            raise ValueError(
                f"robustness records of different protocols cannot share one table: {first.path} and "
                f"{run.path} differ in {'; '.join(differences)}"
            )


def _aligned_curves(records: list[RobustnessRecord], by_iteration: bool) -> tuple[np.ndarray, np.ndarray]:
    """(x, values of shape (seeds, len(x))): every seed's robustness on the union of evaluation points."""
    xs = [record.iterations if by_iteration else record.timesteps for record in records]
    x = np.unique(np.concatenate(xs))
    values = np.full((len(records), len(x)), np.nan)
    for row, (points, record) in enumerate(zip(xs, records, strict=True)):
        values[row, np.searchsorted(x, points)] = record.robustness
    return x, values


def _summary_entry(value: MeanSE | None) -> dict[str, float | int | None] | None:
    """A JSON-safe cell: NaN and inf become null."""
    if value is None:
        return None
    finite = {
        name: number if math.isfinite(number) else None
        for name, number in (("mean", value.mean), ("sem", value.sem))
    }
    return {**finite, "n": value.n}


SPREAD_NOTES = {
    "se": (
        "Cells: mean ± standard error over seeds, as the paper's tables say. The paper's ± values behave "
        "like standard deviations instead (e.g. Hopper RARL 14.267 ± 15.725 on returns >= 0, where a "
        "standard error over 5 seeds cannot exceed the mean): to compare with them, use --spread std."
    ),
    "std": (
        "Cells: mean ± sample standard deviation over seeds (--spread std), which is what the paper's "
        "tables' ± values behave like, although they say standard error."
    ),
}
"""The line under report.md's title that says what the cells' ± is, by ``spread``."""


def _last_point(record: RobustnessRecord) -> int:
    """Where a record's last evaluation lies: its iteration, or its timestep for a plain SB3 run."""
    return int(record.iterations[-1] if record.iterations[-1] >= 0 else record.timesteps[-1])


def final_runs(
    task: str, method: str, runs: list[Run], notes: list[str]
) -> list[tuple[Run, RobustnessRecord]]:
    """The runs (with their records) whose last evaluation is the latest of ``method``'s seeds.

    What "final" compares: a seed that stopped earlier (a crash, a sweep still running, an early stop)
    is left out of the final robustness, the heat map and the K analysis, with a note, instead of
    averaging its earlier protagonist with the others' final ones.
    """
    recorded = [(run, run.record) for run in runs if run.record is not None]
    if not recorded:
        return []
    latest = max(_last_point(record) for _, record in recorded)
    final = []
    for run, record in recorded:
        if _last_point(record) != latest:
            notes.append(
                f"{task}/{method}: {run.path} last evaluated at {_last_point(record)} (the others at "
                f"{latest}); left out of the final robustness, heat map, worst case and K analysis"
            )
        elif not np.isfinite(record.robustness[-1]):
            notes.append(
                f"{task}/{method}: {run.path}'s final robustness is not finite; left out of the final "
                "robustness, heat map, worst case and K analysis"
            )
        else:
            final.append((run, record))
    budgets = {run.n_iterations for run, record in final if run.n_iterations is not None}
    if final and (final[0][1].iterations >= 0).all() and budgets and latest < max(budgets):
        notes.append(
            f"{task}/{method}: the final evaluation is at iteration {latest}, the runs' config asks for "
            f"{max(budgets)} (stopped early, or still running)"
        )
    return final


def _task_order(task: str) -> tuple[int, str]:
    """The paper's tasks in its order (that of ``TASKS``), then any others by name."""
    return (list(TASKS).index(task) if task in TASKS else len(TASKS), task)


def _write(path: Path, text: str, result: Report) -> None:
    write_atomic(path, text)  # a kill leaves the previous file, never a torn one
    result.files.append(path)


_TABLES = ("stability", "robustness", "worst_case")
_FIGURES = ("curves_", "heatmaps_", "k_analysis_")


def _remove_stale_outputs(out_dir: Path, written: set[Path], notes: list[str]) -> None:
    """Remove the tables and figures an earlier report wrote to ``out_dir`` and this one did not (a table
    of results that are gone, a figure of a task no longer there): the folder holds one report only."""
    for path in sorted(out_dir.iterdir()):
        stem, _, suffix = path.name.rpartition(".")
        is_output = (stem in _TABLES and suffix in ("md", "tex")) or (
            stem.startswith(_FIGURES) and suffix in ("png", "pdf")
        )
        if is_output and path.is_file() and path not in written:
            path.unlink()
            notes.append(f"{path.name}: from an earlier report, removed")


def report(
    runs_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    methods: list[str] | None = None,
    title: str | None = None,
    spread: str = "se",
) -> Report:
    """Write every figure and table of ``runs_dir``'s runs to ``out_dir`` (see the module docstring).

    :param methods: the methods to show, in this order; None shows every method, sorted by name.
    :param title: the heading of report.md; None: "Robustness report of <runs_dir>"
    :param spread: the tables' ±: ``"se"`` (standard error over seeds) or ``"std"`` (sample standard
        deviation); summary.json holds the standard error and n either way
    """
    check_choice("spread", spread, SPREADS)  # before anything is written
    runs, notes = load_runs(runs_dir)
    found = sorted({run.method for run in runs})
    unknown = [method for method in methods or () if method not in found]
    if unknown:
        raise ValueError(
            f"methods {', '.join(map(repr, unknown))}: no runs in {runs_dir} (its methods: "
            f"{', '.join(found) or 'none'})"
        )
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    result = Report(notes=notes)
    if methods is not None:
        runs = [run for run in runs if run.method in methods]
    check_protocols(runs)
    order = methods if methods is not None else sorted({run.method for run in runs})
    by_task: dict[str, dict[str, list[Run]]] = defaultdict(lambda: defaultdict(list))
    for run in runs:
        by_task[run.task][run.method].append(run)

    stability: dict[str, dict[str, MeanSE]] = defaultdict(dict)
    final: dict[str, dict[str, MeanSE]] = defaultdict(dict)
    worst_case: dict[str, dict[str, MeanSE]] = defaultdict(dict)
    try:
        plotting = importlib.import_module("sb3_uacer.evaluation.figures")
    except ModuleNotFoundError as error:
        notes.append(f"no figures: {error}")
        plotting = None
    for task, task_runs in sorted(by_task.items(), key=lambda item: _task_order(item[0])):
        method_runs = {method: task_runs[method] for method in order if method in task_runs}
        finals = {method: final_runs(task, method, runs, notes) for method, runs in method_runs.items()}
        ends = {method: _last_point(pairs[0][1]) for method, pairs in finals.items() if pairs}
        if len(set(ends.values())) > 1:
            notes.append(
                f"{task}: the methods' final evaluations lie at different points "
                f"({', '.join(f'{method} {end}' for method, end in ends.items())}): their final "
                "robustness and worst case compare protagonists trained for different lengths"
            )
        if plotting is not None:
            _task_figures(plotting, task, method_runs, finals, out_dir, result)
        for method, runs_here in method_runs.items():
            records = [run.record for run in runs_here if run.record is not None]
            if len(records) == 1:
                notes.append(f"{task}/{method}: one seed with a record; no standard error or confidence band")
            if finals[method]:
                final[method][task] = mean_se([record.robustness[-1] for _, record in finals[method]])
            per_seed = []
            for run in runs_here:
                if run.record is not None and len(run.record) < 2:
                    notes.append(f"{run.path}: one evaluation only; left out of the stability metric")
                elif run.record is not None and not np.isfinite(run.record.robustness).all():
                    notes.append(
                        f"{run.path}: a robustness number is not finite; left out of the stability metric"
                    )
                elif run.record is not None:
                    per_seed.append(training_stability(run.record.robustness))
            if per_seed:
                stability[method][task] = mean_se(per_seed)
            final_ids = {id(run) for run, _ in finals[method]}  # a run without a record is not judged
            returns = [
                run.worst_case_return
                for run in runs_here
                if run.worst_case_return is not None and (run.record is None or id(run) in final_ids)
            ]
            if returns:
                worst_case[method][task] = mean_se(returns)
            else:
                notes.append(f"{task}/{method}: no {WORST_CASE_FILE}; no worst-case return")

    tasks = sorted(by_task, key=_task_order)
    sections = []
    for name, cells, higher, heading in (
        (
            "stability",
            stability,
            False,
            "Training stability (per seed, the mean % decrease over the evaluations that fell, 0 if "
            "none; lower is better)",
        ),
        ("robustness", final, True, "Final robustness (mean return over the grid; higher is better)"),
        ("worst_case", worst_case, True, "Return against the worst-case adversary (higher is better)"),
    ):
        rows: Cells = {method: cells[method] for method in order if method in cells}
        if not rows:
            notes.append(f"no {name} results; no {name} table")
            continue
        columns = [task for task in tasks if any(task in values for values in rows.values())]
        markdown = markdown_table(rows, higher_is_better=higher, columns=columns, spread=spread)
        _write(out_dir / f"{name}.md", markdown, result)
        latex = latex_table(rows, higher_is_better=higher, columns=columns, spread=spread)
        _write(out_dir / f"{name}.tex", latex, result)
        sections.append(f"## {heading}\n\n{markdown}")

    summary = {
        task: {
            method: {
                "seeds": sorted(run.seed for run in by_task[task][method]),
                "stability": _summary_entry(stability[method].get(task)),
                "final_robustness": _summary_entry(final[method].get(task)),
                "worst_case_return": _summary_entry(worst_case[method].get(task)),
            }
            for method in order
            if method in by_task[task]
        }
        for task in tasks
    }
    _write(out_dir / "summary.json", json.dumps(summary, indent=2, allow_nan=False) + "\n", result)
    if not runs:
        notes.append(f"no runs found in {runs_dir}")
    _remove_stale_outputs(out_dir, {*result.files, out_dir / "report.md"}, notes)
    figures = [f"- [{path.name}]({path.name})" for path in result.files if path.suffix == ".png"]
    text = "\n".join(
        [
            f"# {title or f'Robustness report of {runs_dir}'}",
            "",
            SPREAD_NOTES[spread],
            "",
            *sections,
            "## Figures",
            "",
            *(figures or ["none"]),
            "",
            "## Notes",
            "",
            *([f"- {note}" for note in notes] or ["none"]),
            "",
        ]
    )
    _write(out_dir / "report.md", text, result)
    return result


def _task_figures(
    plotting: ModuleType,
    task: str,
    method_runs: dict[str, list[Run]],
    finals: dict[str, list[tuple[Run, RobustnessRecord]]],
    out_dir: Path,
    result: Report,
) -> None:
    """The curves, heat maps and K-analysis box plots of one task (``plotting``: the figures module, which needs matplotlib)."""
    recorded = {
        method: [(run, run.record) for run in runs if run.record is not None]
        for method, runs in method_runs.items()
    }
    recorded = {method: pairs for method, pairs in recorded.items() if pairs}
    if not recorded:
        result.notes.append(f"{task}: no robustness records; no figures")
        return
    records = [record for pairs in recorded.values() for _, record in pairs]
    by_iteration = all((record.iterations >= 0).all() for record in records)
    curves = {
        method: _aligned_curves([record for _, record in pairs], by_iteration)
        for method, pairs in recorded.items()
    }
    figure = plotting.plot_robustness_curves(
        curves, title=task, xlabel="iteration" if by_iteration else "timesteps"
    )
    result.files += plotting.save_figure(figure, out_dir / f"curves_{task}")

    grid = records[0].grid
    final_grids = {}
    for method in recorded:
        matching = [record.grids[-1] for _, record in finals[method] if record.grid == grid]
        if len(matching) < len(finals[method]):
            result.notes.append(
                f"{task}/{method}: {len(finals[method]) - len(matching)} seed(s) swept another grid; "
                "not in the heat map"
            )
        if matching:
            final_grids[method] = np.mean(matching, axis=0)
    result.files += plotting.save_figure(
        plotting.plot_heatmaps(final_grids, grid, title=task), out_dir / f"heatmaps_{task}"
    )

    families: dict[str, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for method in recorded:
        for run, record in finals[method]:
            if run.n_critics is not None:
                families[run.family][run.n_critics].append(float(record.robustness[-1]))
    for family, by_size in sorted(families.items()):
        if len(by_size) >= 2:
            figure = plotting.plot_ensemble_size(by_size, title=f"{task}: {family}")
            result.files += plotting.save_figure(figure, out_dir / f"k_analysis_{task}_{family}")
