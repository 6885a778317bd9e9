"""Labelled picture grids (evdepth.panels): every panel titled, keys drawn with the panels' own colour maps
and scales; the evaluation strip's and the data preview's panels titled."""

from __future__ import annotations

import numpy as np
import pytest

from evdepth.errors import EvdepthInputError
from evdepth.eval.images import WindowPictures
from evdepth.panels import (
    DEPTH_TICK_MULTIPLES,
    Keys,
    Panel,
    depth_bar,
    figure_rgb,
    flow_wheel,
    labelled_grid,
    panel_figure,
)
from evdepth.viz import depth_rgb, flow_rgb

H, W = 12, 16


def _image(value: int) -> np.ndarray:
    return np.full((H, W, 3), value, dtype=np.uint8)


def test_every_panel_has_its_title_and_the_keys_are_there():
    rows = [[Panel(f"panel {i}{j}", _image(40 * i + j)) for j in range(3)] for i in range(2)]
    fig = panel_figure(rows, Keys(events=True, min_depth=2.0, max_flow=1.5), title="a grid")
    images = [ax for ax in fig.axes if ax.images and ax.get_title().startswith("panel")]
    assert sorted(ax.get_title() for ax in images) == sorted(p.title for row in rows for p in row)
    titles = {ax.get_title() for ax in fig.axes}
    assert {"depth", "flow"} <= titles
    (bar,) = [ax for ax in fig.axes if ax.get_title() == "depth"]
    labels = [t.get_text() for t in bar.get_yticklabels()]
    assert labels == [f"{m * 2.0:.3g} m" for m in DEPTH_TICK_MULTIPLES] + ["far"]
    (events,) = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert [t.get_text() for t in events.get_texts()] == ["positive", "negative"]
    rgb = figure_rgb(fig, dpi=60)
    assert rgb.dtype == np.uint8 and rgb.ndim == 3 and rgb.shape[2] == 3


def test_depth_bar_rows_are_the_colours_of_their_tick_depths():
    column, ticks = depth_bar(3.0)
    for (row, label), multiple in zip(ticks, DEPTH_TICK_MULTIPLES, strict=False):
        expected = depth_rgb(np.array([[3.0 * multiple]]), min_depth=3.0)[0, 0]
        assert label == f"{3.0 * multiple:.3g} m"
        np.testing.assert_allclose(column[round(row), 0].astype(int), expected.astype(int), atol=3)
    np.testing.assert_array_equal(column[0, 0], depth_rgb(np.array([[3.0]]), min_depth=3.0)[0, 0])


def test_flow_wheel_pixels_are_the_colours_of_their_flows():
    wheel = flow_wheel(2.0)
    half = wheel.shape[0] // 2
    for u, v in ((2.0, 0.0), (0.0, 2.0), (-2.0, 0.0), (0.0, -1.0)):
        col, row = half + round(u / 2.0 * half), half + round(v / 2.0 * half)
        expected = flow_rgb(np.array([[[u]], [[v]]]), max_flow=2.0)[0, 0]
        np.testing.assert_array_equal(wheel[row, col], expected)
    np.testing.assert_array_equal(wheel[half, half], [255, 255, 255])  # zero flow
    np.testing.assert_array_equal(wheel[0, 0], [255, 255, 255])  # outside the disk


def test_panels_of_different_sizes_are_refused():
    with pytest.raises(EvdepthInputError, match=r"rows\[0\]\[1\]"):
        labelled_grid([[Panel("a", _image(0)), Panel("b", np.zeros((H, W + 1, 3), np.uint8))]])


def test_the_evaluation_strip_titles_every_panel():
    rng = np.random.default_rng(0)
    pictures = WindowPictures(
        events=rng.poisson(1.0, (2, H, W)).astype(float),
        iwe_pred=rng.poisson(1.0, (2, H, W)).astype(float),
        depth_pred=rng.uniform(1, 5, (H, W)),
        flow_pred=rng.normal(0, 1, (2, H, W)),
        iwe_gt=rng.poisson(1.0, (2, H, W)).astype(float),
        depth_gt=rng.uniform(1, 5, (H, W)),
        flow_gt=rng.normal(0, 1, (2, H, W)),
    )
    images = pictures.render()
    strip = {k: v for k, v in images.items() if k != "summary"}
    panels, keys = pictures.summary_panels(strip, near=1.2, max_flow=0.8)
    assert [p.title for p in panels] == [
        "events of the window",
        "IWE, predicted flow",
        "IWE, GT flow",
        "predicted depth (median-scaled)",
        "GT depth (black: none)",
        "predicted flow (1 bin)",
        "GT flow (1 bin)",
    ]
    assert keys == Keys(events=True, min_depth=1.2, max_flow=0.8)
    assert images["summary"].shape[0] > H and images["summary"].shape[1] > 7 * W
