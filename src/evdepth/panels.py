"""Labelled picture grids: the RGB panels of :mod:`evdepth.viz` with a title each, and beside them the keys
that make them readable — what red and blue events are, a depth colour bar in metres, the flow colour wheel
with its scale in pixels per bin.

The keys are drawn with the colour maps themselves (:func:`~evdepth.viz.events_rgb`,
:func:`~evdepth.viz.depth_rgb`, :func:`~evdepth.viz.flow_rgb`) at the scales the panels were drawn with, so
a colour on the key is exactly the colour of that value in the panels. Used by the ``evdepth-data`` preview
grids and the evaluation's ``*_summary`` strips (:mod:`evdepth.eval.images`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from evdepth.errors import input_error
from evdepth.viz import depth_rgb, events_rgb, flow_rgb

#: Depths on the colour bar's ticks, as multiples of its nearest (full-brightness) depth.
DEPTH_TICK_MULTIPLES = (1.0, 1.5, 2.0, 3.0, 5.0, 10.0)
#: Levels of the colour bar (1 = the nearest depth, 0 = infinitely far) and the flow wheel's side [px].
_BAR_LEVELS = 256
_WHEEL_SIDE = 101
#: Smallest panel width [in], so that titles fit, and the font size of titles and keys.
_MIN_PANEL_INCHES = 1.7
_FONT_SIZE = 7.5


@dataclass(frozen=True)
class Panel:
    """One picture of a grid: its ``title`` and the (H, W, 3) uint8 RGB ``image``."""

    title: str
    image: np.ndarray


@dataclass(frozen=True)
class Keys:
    """The keys drawn beside a grid, at the scales its panels were drawn with.

    Attributes:
        events: the key of the event colours (positive red, negative blue).
        min_depth: the depth drawn at full brightness by :func:`~evdepth.viz.depth_rgb` [m]; None: no bar.
        max_flow: the flow magnitude drawn fully saturated by :func:`~evdepth.viz.flow_rgb` [px/bin]; None:
            no wheel.
    """

    events: bool = False
    min_depth: float | None = None
    max_flow: float | None = None


def depth_bar(min_depth: float) -> tuple[np.ndarray, list[tuple[float, str]]]:
    """The depth colour bar: an (_BAR_LEVELS, 1, 3) RGB column, nearest depth at the top (row 0), and its
    ticks as (row, label in metres). Row r shows inverse-depth level 1 - r / (_BAR_LEVELS - 1), i.e. depth
    ``min_depth / level`` (the bottom row: infinitely far)."""
    levels = 1.0 - np.arange(_BAR_LEVELS) / (_BAR_LEVELS - 1)
    depths = np.where(levels > 0, min_depth / np.maximum(levels, 1e-12), np.inf)[:, None]
    column = depth_rgb(np.where(np.isfinite(depths), depths, 1e30), min_depth=min_depth)
    ticks = [((1.0 - 1.0 / m) * (_BAR_LEVELS - 1), f"{m * min_depth:.3g} m") for m in DEPTH_TICK_MULTIPLES]
    return column, [*ticks, (_BAR_LEVELS - 1, "far")]


def flow_wheel(max_flow: float) -> np.ndarray:
    """The flow key: a (_WHEEL_SIDE, _WHEEL_SIDE, 3) RGB disk whose pixel at offset (u, v) from the centre
    is the colour of the flow (u, v), the rim at ``max_flow`` px/bin (white outside the disk)."""
    half = _WHEEL_SIDE // 2
    v, u = (np.mgrid[-half : half + 1, -half : half + 1] / half) * max_flow
    wheel = flow_rgb(np.stack([u, v]), max_flow=max_flow)
    wheel[np.hypot(u, v) > max_flow] = 255
    return wheel


def _event_colours() -> tuple[np.ndarray, np.ndarray]:
    """The RGB colours [0, 1] of one positive and one negative event at full scale."""
    frame = np.array([[[0.0, 1.0]], [[1.0, 0.0]]])  # (2, 1, 2): pixel 0 positive, pixel 1 negative
    rgb = events_rgb(frame, max_count=1.0)[0] / 255.0
    return rgb[0], rgb[1]


def _key_kinds(keys: Keys) -> list[str]:
    on = (("events", keys.events), ("depth", keys.min_depth is not None), ("flow", keys.max_flow is not None))
    return [kind for kind, shown in on if shown]


def _draw_key(fig: Figure, spec, kind: str, keys: Keys) -> None:
    """One key in the grid cell ``spec`` (spanning every row of panels)."""
    ax = fig.add_subplot(spec)
    if kind == "events":
        positive, negative = _event_colours()
        ax.legend(
            handles=[Patch(color=positive, label="positive"), Patch(color=negative, label="negative")],
            loc="center",
            fontsize=_FONT_SIZE,
            title="events",
            title_fontsize=_FONT_SIZE,
            frameon=False,
        )
        ax.set_axis_off()
    elif kind == "depth":
        column, ticks = depth_bar(float(keys.min_depth))
        ax.imshow(column, aspect="auto", interpolation="nearest")
        ax.set_xticks([])
        ax.yaxis.tick_right()
        ax.set_yticks([r for r, _ in ticks], [label for _, label in ticks], fontsize=_FONT_SIZE)
        ax.set_title("depth", fontsize=_FONT_SIZE)
    else:
        m = float(keys.max_flow)
        ax.imshow(flow_wheel(m), extent=(-m, m, m, -m), interpolation="nearest")
        ticks = [-m, 0.0, m]
        labels = [f"{-m:.2g}", "0", f"{m:.2g}"]
        ax.set_xticks(ticks, labels, fontsize=_FONT_SIZE)
        ax.set_yticks(ticks, labels, fontsize=_FONT_SIZE)
        ax.set_xlabel("u [px/bin]", fontsize=_FONT_SIZE)
        ax.set_ylabel("v [px/bin], down", fontsize=_FONT_SIZE)
        ax.set_title("flow", fontsize=_FONT_SIZE)


#: Width of each key's column [in] (the flow wheel's: the panels' height, at least this).
_KEY_INCHES = {"events": 0.9, "depth": 0.3, "flow": 1.2}


def panel_figure(
    rows: Sequence[Sequence[Panel]],
    keys: Keys = Keys(),
    title: str | None = None,
    pixel_inches: float = 0.015,
) -> Figure:
    """A figure of ``rows`` of titled panels (equal image sizes), each key in a column of its own on the
    right, as tall as the panels.

    ``pixel_inches``: the size of one image pixel in the figure (the panels are at least
    ``_MIN_PANEL_INCHES`` wide, so that their titles fit).
    """
    if not rows or not all(rows):
        raise input_error("panel_figure", "rows", "at least one panel in every row", "an empty row")
    h, w = rows[0][0].image.shape[:2]
    for i, row in enumerate(rows):
        for j, panel in enumerate(row):
            if panel.image.shape != (h, w, 3):
                raise input_error("panel_figure", f"rows[{i}][{j}]", f"shape {(h, w, 3)}", panel.image.shape)
    n_cols = max(len(r) for r in rows)
    panel_w = max(_MIN_PANEL_INCHES, w * pixel_inches)
    panel_h = panel_w * h / w
    kinds = _key_kinds(keys)
    key_widths = [max(_KEY_INCHES[k], panel_h) if k == "flow" else _KEY_INCHES[k] for k in kinds]
    height = max(len(rows) * (panel_h + 0.35), 1.9) + (0.3 if title else 0.0)
    # Tick labels and axis labels of the keys take about 0.5 in beside each key.
    fig = Figure(
        figsize=(n_cols * panel_w + sum(key_widths) + 0.5 * len(kinds), height), layout="constrained"
    )
    spec = fig.add_gridspec(len(rows), n_cols + len(kinds), width_ratios=[panel_w] * n_cols + key_widths)
    for i, row in enumerate(rows):
        for j, panel in enumerate(row):
            ax = fig.add_subplot(spec[i, j])
            ax.imshow(panel.image, interpolation="nearest")
            ax.set_title(panel.title, fontsize=_FONT_SIZE)
            ax.set_axis_off()
    for k, kind in enumerate(kinds):
        _draw_key(fig, spec[:, n_cols + k], kind, keys)
    if title:
        fig.suptitle(title, fontsize=_FONT_SIZE + 1)
    return fig


def figure_rgb(fig: Figure, dpi: int = 110) -> np.ndarray:
    """Render ``fig`` (Agg canvas) into an (H, W, 3) uint8 RGB array."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    fig.set_dpi(dpi)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def labelled_grid(
    rows: Sequence[Sequence[Panel]], keys: Keys = Keys(), title: str | None = None, dpi: int = 110
) -> np.ndarray:
    """:func:`panel_figure` rendered into an (H, W, 3) uint8 RGB array (for :func:`~evdepth.viz.save_png`
    and MLflow images)."""
    return figure_rgb(panel_figure(rows, keys, title), dpi)
