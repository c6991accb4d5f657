"""Results tables: bold/underline placement in both directions, ties, missing cells, escaping."""

import math

import pytest

from sb3_uacer.evaluation import MeanSE
from sb3_uacer.evaluation.tables import latex_escape, latex_table, markdown_table, rank_marks

# Two tasks; "B" lacks task Y; "C" and "D" tie on X.
CELLS = {
    "A": {"X": MeanSE(2.0, 0.5, 5), "Y": MeanSE(10.0, 1.0, 5)},
    "B": {"X": MeanSE(1.0, 0.25, 5)},
    "C": {"X": MeanSE(3.0, 0.1, 5), "Y": MeanSE(30.0, 2.0, 5)},
    "D": {"X": MeanSE(3.0, 0.2, 5), "Y": MeanSE(20.0, 3.0, 1)},
}


def test_lower_is_better_marks_the_lowest_bold_and_the_next_underlined():
    assert rank_marks(CELLS, ["X", "Y"], higher_is_better=False) == {
        ("B", "X"): "best",
        ("A", "X"): "second",
        ("A", "Y"): "best",
        ("D", "Y"): "second",
    }


def test_higher_is_better_marks_ties_alike():
    assert rank_marks(CELLS, ["X", "Y"], higher_is_better=True) == {
        ("C", "X"): "best",
        ("D", "X"): "best",
        ("A", "X"): "second",
        ("C", "Y"): "best",
        ("D", "Y"): "second",
    }


def test_ranks_use_the_printed_numbers_and_skip_nan():
    cells = {
        "a": {"t": MeanSE(1.0004, 0.1, 3)},
        "b": {"t": MeanSE(1.0001, 0.1, 3)},
        "c": {"t": MeanSE(math.nan, 0, 3)},
    }
    assert rank_marks(cells, ["t"], higher_is_better=True, decimals=3) == {
        ("a", "t"): "best",
        ("b", "t"): "best",
    }
    assert rank_marks(cells, ["t"], higher_is_better=True, decimals=4) == {
        ("a", "t"): "best",
        ("b", "t"): "second",
    }


def test_markdown_table():
    assert markdown_table(CELLS, higher_is_better=False) == (
        "| Method | X | Y |\n"
        "|---|---|---|\n"
        "| A | <u>2.000 ± 0.500</u> | **10.000 ± 1.000** |\n"
        "| B | **1.000 ± 0.250** | — |\n"
        "| C | 3.000 ± 0.100 | 30.000 ± 2.000 |\n"
        "| D | 3.000 ± 0.200 | <u>20.000 (n=1)</u> |\n"
    )


def test_latex_table_with_infinite_stability_and_escaped_names():
    cells = {
        "w/o_TDU": {"Walker & co": MeanSE(math.inf, math.nan, 2)},
        "UACER": {"Walker & co": MeanSE(1.5, 0.25, 2)},
    }
    assert latex_table(cells, higher_is_better=False, decimals=1) == (
        "\\begin{tabular}{c | c}\n"
        "  \\toprule\n"
        "  Method & Walker \\& co \\\\\n"
        "  \\midrule\n"
        "  w/o\\_TDU & \\underline{$\\infty$} \\\\\n"
        "  UACER & {\\boldmath $1.5\\pm0.2$} \\\\\n"
        "  \\bottomrule\n"
        "\\end{tabular}\n"
    )


@pytest.mark.parametrize(
    ("text", "escaped"),
    [
        ("a_b&c%", r"a\_b\&c\%"),
        ("{x}#$", r"\{x\}\#\$"),
        ("a\\b", r"a\textbackslash{}b"),
        ("~^", r"\textasciitilde{}\textasciicircum{}"),
    ],
)
def test_latex_escape(text, escaped):
    assert latex_escape(text) == escaped


def test_a_cell_from_fewer_seeds_than_the_others_names_its_count():
    cells = {"A": {"X": MeanSE(2.0, 0.5, 5)}, "B": {"X": MeanSE(1.0, 0.25, 3)}}
    assert markdown_table(cells, higher_is_better=True).splitlines()[2:] == [
        "| A | **2.000 ± 0.500** |",
        "| B | <u>1.000 ± 0.250 (n=3)</u> |",
    ]
    assert r"\underline{$1.000\pm0.250$ ($n=3$)}" in latex_table(cells, higher_is_better=True)


def test_spread_std_prints_the_sample_standard_deviation():
    cells = {"A": {"X": MeanSE(2.0, 0.5, 4)}, "B": {"X": MeanSE(1.0, 0.25, 4)}}
    assert markdown_table(cells, higher_is_better=True, spread="std").splitlines()[2:] == [
        "| A | **2.000 ± 1.000** |",  # 0.5 * sqrt(4)
        "| B | <u>1.000 ± 0.500</u> |",
    ]
    assert "{\\boldmath $2.000\\pm1.000$}" in latex_table(cells, higher_is_better=True, spread="std")
    with pytest.raises(ValueError, match=r"spread must be one of 'se', 'std', got 'var'"):
        markdown_table(cells, higher_is_better=True, spread="var")
