"""The paper's robustness figures: curves over training, heat maps of the final grid, box plots over K.

Figures are built with matplotlib's object API (``matplotlib.figure.Figure``), never pyplot, so they
render with the Agg (PNG) and PDF canvases on a headless machine and leave the user's pyplot backend
and open figures alone. Every function returns its Figure and, given a path stem, writes
``<stem>.png`` and ``<stem>.pdf``.
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from sb3_uacer.common.files import write_atomic
from sb3_uacer.common.optional import missing_extra
from sb3_uacer.envs import RobustnessGrid
from sb3_uacer.evaluation.metrics import confidence_band

try:
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
except ModuleNotFoundError as error:
    raise missing_extra(error, "plots", "The figures (sb3_uacer.evaluation.figures)") from error

_PANEL_INCHES = 3.2


def save_figure(figure: Figure, stem: str | os.PathLike[str]) -> list[Path]:
    """Write ``figure`` as ``<stem>.png`` (150 dpi) and ``<stem>.pdf``, each whole or not at all (a kill
    leaves the previous file); return both paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_name(f"{stem.name}.png"), stem.with_name(f"{stem.name}.pdf")]
    for path in paths:
        image = io.BytesIO()
        figure.savefig(image, format=path.suffix[1:], dpi=150)
        write_atomic(path, image.getvalue())
    return paths


def plot_robustness_curves(
    curves: Mapping[str, tuple[ArrayLike, ArrayLike]],
    stem: str | os.PathLike[str] | None = None,
    *,
    confidence: float = 0.95,
    title: str | None = None,
    xlabel: str = "iteration",
    ylabel: str = "robustness (mean return over the grid)",
) -> Figure:
    """Robustness over training per method: the mean over seeds and its ``confidence`` band.

    The paper's figure "comparison_with_baselines" (and its ablation figures).

    :param curves: method -> (x, values) with x the evaluation points (iterations or timesteps) and
        values of shape (seeds, len(x)), NaN where a seed has no evaluation. With one seed the band
        is empty and only the mean is drawn.
    """
    figure = Figure(figsize=(6.0, 4.0), layout="constrained")
    axes = figure.subplots()
    for method, (x, values) in curves.items():
        band = confidence_band(values, confidence)
        (line,) = axes.plot(np.asarray(x), band.mean, label=method)
        axes.fill_between(
            np.asarray(x), band.lower, band.upper, color=line.get_color(), alpha=0.2, linewidth=0
        )
    axes.set(xlabel=xlabel, ylabel=ylabel, title=title)
    axes.legend()
    axes.grid(alpha=0.3)
    if stem is not None:
        save_figure(figure, stem)
    return figure


def _tick_labels(values: tuple[float, ...]) -> list[str]:
    return [f"{value:.3g}" for value in values]


def plot_heatmaps(
    grids: Mapping[str, ArrayLike],
    grid: RobustnessGrid,
    stem: str | os.PathLike[str] | None = None,
    *,
    title: str | None = None,
    cmap: str = "coolwarm",
) -> Figure:
    """One heat map of the mean return per grid point for each method, all on one colour scale.

    The paper's figure "heatmap".

    Rows are ``grid.rows`` (y axis, the first value at the top), columns ``grid.columns`` (x axis);
    each panel's title carries the grid mean, the robustness number. The orientation and the
    colour map are those of the reference code's ``plot_results.py`` (``gen_heatmap``), so that the
    maps can be set beside the paper's.

    :param grids: method -> array of shape ``grid.shape``.
    """
    arrays = {method: np.asarray(values, dtype=np.float64) for method, values in grids.items()}
    if not arrays:
        raise ValueError("plot_heatmaps needs at least one grid")
    for method, values in arrays.items():
        if values.shape != grid.shape:
            raise ValueError(f"the grid of {method!r} has shape {values.shape}, expected {grid.shape}")
    stacked = np.stack(list(arrays.values()))
    norm = Normalize(vmin=float(np.nanmin(stacked)), vmax=float(np.nanmax(stacked)))
    figure = Figure(figsize=(_PANEL_INCHES * len(arrays) + 1.0, _PANEL_INCHES + 0.4), layout="constrained")
    panels = figure.subplots(1, len(arrays), squeeze=False)[0]
    for axes, (method, values) in zip(panels, arrays.items(), strict=True):
        image = axes.imshow(values, origin="upper", aspect="auto", cmap=cmap, norm=norm)
        axes.set_xticks(range(grid.shape[1]), _tick_labels(grid.column_values), rotation=90)
        axes.set_yticks(range(grid.shape[0]), _tick_labels(grid.row_values))
        axes.set(xlabel=grid.columns, ylabel=grid.rows, title=f"{method}\nmean {np.nanmean(values):.1f}")
    figure.colorbar(image, ax=list(panels), label="return")
    if title is not None:
        figure.suptitle(title)
    if stem is not None:
        save_figure(figure, stem)
    return figure


def plot_ensemble_size(
    values: Mapping[int, ArrayLike],
    stem: str | os.PathLike[str] | None = None,
    *,
    title: str | None = None,
    ylabel: str = "robustness (mean return over the grid)",
) -> Figure:
    """Box plots of robustness numbers against the ensemble size K (the paper's figure "k_analysis").

    :param values: K -> the robustness numbers of that K (e.g. each seed's final one); NaN is ignored.
        Each box sits at x = K, and the individual numbers are drawn over it.
    """
    sizes = sorted(values)
    samples = [np.asarray(values[size], dtype=np.float64).ravel() for size in sizes]
    samples = [sample[~np.isnan(sample)] for sample in samples]
    figure = Figure(figsize=(6.0, 4.0), layout="constrained")
    axes = figure.subplots()
    axes.boxplot(samples, positions=sizes, widths=0.6)
    for size, sample in zip(sizes, samples, strict=True):
        axes.scatter(np.full(sample.shape, size), sample, s=12, color="black", alpha=0.6, zorder=3)
    axes.set(xlabel="ensemble size K", ylabel=ylabel, title=title)
    axes.grid(alpha=0.3, axis="y")
    if stem is not None:
        save_figure(figure, stem)
    return figure
