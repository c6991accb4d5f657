"""Markdown and LaTeX results tables in the style of the paper's Tables III and IV.

Rows are methods, columns tasks, cells mean +- standard error over seeds (:class:`MeanSE`), or
+- the sample standard deviation with ``spread="std"`` (``sem * sqrt(n)``). In each
column the best mean is bold and the second best underlined; "best" is the lowest for the stability
metric and the highest for returns. Ranks use the means as printed (rounded to ``decimals``), so equal
printed numbers get equal marks. A missing cell prints a dash; a cell from fewer seeds than the
table's fullest cell names its count, ``(n=2)``, and one from a single seed prints its mean alone, with
``(n=1)``, since it has no standard error; an infinite mean (a stability metric with a fall from zero)
prints without a standard error.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Literal

from sb3_uacer.common.registry import check_choice
from sb3_uacer.evaluation.metrics import MeanSE

Cells = Mapping[str, Mapping[str, MeanSE]]
Mark = Literal["best", "second"]
SPREADS = ("se", "std")
"""What a cell's +- is: the standard error over seeds, or the sample standard deviation."""
_LATEX_SPECIALS = {c: "\\" + c for c in "&%$#_{}"} | {
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "\\": r"\textbackslash{}",
}


def rank_marks(
    cells: Cells, columns: Sequence[str], higher_is_better: bool, decimals: int = 3
) -> dict[tuple[str, str], Mark]:
    """``(row, column) -> "best" | "second"`` for the best and second-best printed means of each column."""
    marks: dict[tuple[str, str], Mark] = {}
    for column in columns:
        means = {
            row: round(values[column].mean, decimals)
            for row, values in cells.items()
            if column in values and not math.isnan(values[column].mean)
        }
        ranked = sorted(set(means.values()), reverse=higher_is_better)
        for row, mean in means.items():
            if mean == ranked[0]:
                marks[row, column] = "best"
            elif len(ranked) > 1 and mean == ranked[1]:
                marks[row, column] = "second"
    return marks


def _columns(cells: Cells, columns: Sequence[str] | None) -> list[str]:
    """The given columns, or every column in order of first appearance."""
    if columns is not None:
        return list(columns)
    return list(dict.fromkeys(column for values in cells.values() for column in values))


def _cell_text(value: MeanSE, decimals: int, latex: bool, full_n: int, spread: str) -> str:
    """``mean ± spread``, or the mean alone where there is no spread (one seed, an infinite mean);
    with the seed count when it is below ``full_n``, the table's largest."""
    if math.isinf(value.mean):
        mean = ("" if value.mean > 0 else "-") + (r"\infty" if latex else "∞")
    else:
        mean = f"{value.mean:.{decimals}f}"
    no_sem = value.n == 1 or math.isnan(value.sem)
    fewer = value.n == 1 or value.n < full_n
    width = value.sem * math.sqrt(value.n) if spread == "std" else value.sem
    if latex:
        text = f"${mean}$" if no_sem else f"${mean}\\pm{width:.{decimals}f}$"
        return text + (f" ($n={value.n}$)" if fewer else "")
    text = mean if no_sem else f"{mean} ± {width:.{decimals}f}"
    return text + (f" (n={value.n})" if fewer else "")


def _full_n(cells: Cells) -> int:
    """The most seeds behind any cell of the table."""
    return max((value.n for values in cells.values() for value in values.values()), default=0)


def markdown_table(
    cells: Cells,
    *,
    higher_is_better: bool,
    columns: Sequence[str] | None = None,
    decimals: int = 3,
    row_header: str = "Method",
    spread: str = "se",
) -> str:
    """A GitHub Markdown table; the second best is underlined with ``<u>``, which GitHub renders."""
    check_choice("spread", spread, SPREADS)
    columns = _columns(cells, columns)
    marks = rank_marks(cells, columns, higher_is_better, decimals)
    full_n = _full_n(cells)

    def cell(row: str, column: str) -> str:
        if column not in cells[row]:
            return "—"
        text = _cell_text(cells[row][column], decimals, latex=False, full_n=full_n, spread=spread)
        mark = marks.get((row, column))
        return f"**{text}**" if mark == "best" else f"<u>{text}</u>" if mark == "second" else text

    def line(entries: Sequence[str]) -> str:
        return "| " + " | ".join(entry.replace("|", r"\|") for entry in entries) + " |"

    lines = [line([row_header, *columns]), "|" + "---|" * (len(columns) + 1)]
    lines += [line([row, *(cell(row, column) for column in columns)]) for row in cells]
    return "\n".join(lines) + "\n"


def latex_escape(text: str) -> str:
    """``text`` with LaTeX's special characters escaped."""
    return "".join(_LATEX_SPECIALS.get(character, character) for character in text)


def latex_table(
    cells: Cells,
    *,
    higher_is_better: bool,
    columns: Sequence[str] | None = None,
    decimals: int = 3,
    row_header: str = "Method",
    spread: str = "se",
) -> str:
    """A LaTeX ``tabular`` (needs the booktabs package), best in ``\\boldmath``, second ``\\underline``."""
    check_choice("spread", spread, SPREADS)
    columns = _columns(cells, columns)
    marks = rank_marks(cells, columns, higher_is_better, decimals)
    full_n = _full_n(cells)

    def cell(row: str, column: str) -> str:
        if column not in cells[row]:
            return "--"
        text = _cell_text(cells[row][column], decimals, latex=True, full_n=full_n, spread=spread)
        mark = marks.get((row, column))
        return (
            f"{{\\boldmath {text}}}"
            if mark == "best"
            else f"\\underline{{{text}}}"
            if mark == "second"
            else text
        )

    def line(entries: Sequence[str]) -> str:
        return "  " + " & ".join(entries) + r" \\"

    lines = [
        r"\begin{tabular}{" + "c | " * len(columns) + "c}",
        r"  \toprule",
        line([latex_escape(row_header), *(latex_escape(column) for column in columns)]),
        r"  \midrule",
        *(line([latex_escape(row), *(cell(row, column) for column in columns)]) for row in cells),
        r"  \bottomrule",
        r"\end{tabular}",
    ]
    return "\n".join(lines) + "\n"
