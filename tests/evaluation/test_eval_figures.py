"""Figures: files written, one colour scale for all heat maps, labels, and the plotted numbers."""

import numpy as np
import pytest
from matplotlib.collections import PathCollection, PolyCollection

from sb3_uacer.envs import RobustnessGrid
from sb3_uacer.evaluation import confidence_band
from sb3_uacer.evaluation.figures import (
    plot_ensemble_size,
    plot_heatmaps,
    plot_robustness_curves,
    save_figure,
)

GRID = RobustnessGrid("mass:torso", (5.0, 10.0, 15.0), "friction", (0.1, 0.7))


def _assert_written(stem) -> None:
    png, pdf = stem.with_name(stem.name + ".png"), stem.with_name(stem.name + ".pdf")
    assert png.read_bytes().startswith(b"\x89PNG") and png.stat().st_size > 1000
    assert pdf.read_bytes().startswith(b"%PDF") and pdf.stat().st_size > 1000


def test_heatmaps_share_one_colour_scale_and_carry_parameter_names(tmp_path):
    grids = {"UACER": np.arange(6.0).reshape(3, 2), "QARL": -np.arange(6.0).reshape(3, 2) * 2}
    figure = plot_heatmaps(grids, GRID, tmp_path / "heat", title="WalkerRun")
    _assert_written(tmp_path / "heat")
    panels = [axes for axes in figure.axes if axes.images]
    assert len(panels) == 2
    for axes, (method, values) in zip(panels, grids.items(), strict=True):
        (image,) = axes.images
        assert (image.norm.vmin, image.norm.vmax) == (-10.0, 5.0)  # the range of both grids together
        np.testing.assert_array_equal(image.get_array(), values)  # rows of the grid are rows of the image
        assert axes.yaxis_inverted() and image.get_cmap().name == "coolwarm"  # the reference's look
        assert axes.get_xlabel() == "friction" and axes.get_ylabel() == "mass:torso"
        assert [label.get_text() for label in axes.get_xticklabels()] == ["0.1", "0.7"]
        assert [label.get_text() for label in axes.get_yticklabels()] == ["5", "10", "15"]
        assert axes.get_title() == f"{method}\nmean {values.mean():.1f}"
    assert panels[0].images[0].norm is panels[1].images[0].norm
    assert figure.get_suptitle() == "WalkerRun"


def test_heatmaps_refuse_a_grid_of_the_wrong_shape():
    with pytest.raises(ValueError, match=r"shape \(2, 3\), expected \(3, 2\)"):
        plot_heatmaps({"UACER": np.zeros((2, 3))}, GRID)


def test_curves_show_the_mean_and_the_confidence_band(tmp_path):
    x = np.array([5, 10, 15])
    seeds = np.array([[1.0, 2.0, 3.0], [3.0, 4.0, np.nan], [2.0, 9.0, 4.0]])
    figure = plot_robustness_curves({"UACER": (x, seeds), "SAC": (x, seeds[:1] - 5)}, tmp_path / "curves")
    _assert_written(tmp_path / "curves")
    (axes,) = figure.axes
    uacer, sac = axes.lines
    np.testing.assert_array_equal(uacer.get_xdata(), x)
    np.testing.assert_allclose(uacer.get_ydata(), [2.0, 5.0, 3.5])
    np.testing.assert_allclose(sac.get_ydata(), [-4.0, -3.0, -2.0])
    band = confidence_band(seeds)
    (uacer_band, _) = [child for child in axes.collections if isinstance(child, PolyCollection)]
    vertices = uacer_band.get_paths()[0].vertices
    assert vertices[:, 1].min() == pytest.approx(band.lower.min())
    assert vertices[:, 1].max() == pytest.approx(band.upper.max())
    assert [text.get_text() for text in axes.get_legend().get_texts()] == ["UACER", "SAC"]
    assert axes.get_xlabel() == "iteration"


def test_ensemble_size_box_plot_puts_one_box_at_each_k(tmp_path):
    values = {5: [4.0, 5.0, 6.0], 2: [1.0, 3.0, np.nan], 10: [2.0]}
    figure = plot_ensemble_size(values, tmp_path / "k")
    _assert_written(tmp_path / "k")
    (axes,) = figure.axes
    np.testing.assert_array_equal(axes.get_xticks(), [2, 5, 10])
    assert axes.get_xlabel() == "ensemble size K"
    points = [child.get_offsets().tolist() for child in axes.collections if isinstance(child, PathCollection)]
    assert points == [
        [[2.0, 1.0], [2.0, 3.0]],
        [[5.0, 4.0], [5.0, 5.0], [5.0, 6.0]],
        [[10.0, 2.0]],
    ]  # NaN left out
    boxes = [line for line in axes.lines if len(line.get_xdata()) == 5]  # each box's outline: Q1 to Q3
    assert [(min(box.get_ydata()), max(box.get_ydata())) for box in boxes] == [
        (1.5, 2.5),
        (4.5, 5.5),
        (2.0, 2.0),
    ]


def test_save_figure_writes_png_and_pdf_into_new_folders(tmp_path):
    figure = plot_ensemble_size({3: [1.0, 2.0]})
    paths = save_figure(figure, tmp_path / "deep" / "folder" / "fig")
    assert [path.name for path in paths] == ["fig.png", "fig.pdf"]
    _assert_written(tmp_path / "deep" / "folder" / "fig")
