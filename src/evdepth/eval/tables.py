"""The paper's result tables from an :class:`~evdepth.eval.evaluate.EvalResult` (docs/design.md §8,
docs/paper-protocol.md), in the paper's layout with its published rows beside.

- **Table 1** (MVSEC, depth MAE [m]): one column group per evaluated sequence (``outdoor_day1``,
  ``outdoor_night1``, ...) and one for all frames pooled, each with the MAE cutoffs (10 / 20 / 30 m) as
  columns; rows: the model masked by events and dense, the constant-depth prediction the same way
  (per-frame median scaling for all), then the paper's published rows (its Table 1: the paper's own and
  its baselines') in the column groups of the sequences it reports.
- **Table 2** (DSEC, disparity): one row per scale rule (``median``: per frame; ``best``: one factor for
  the whole set, grid-searched; ``approx.``: the training-split ratio; ``per-city``: the authors' fixed
  factor of each city) and method (model, constant depth); columns 1PE, 2PE [%], MAE, RMSE [px] and the
  factor; then the paper's published rows (its Table 2: its two scale rules and the two supervised
  stereo baselines, scored by the DSEC benchmark on the test set).

Formatting only: the figures are the result's means (:mod:`evdepth.eval.depth_metrics`,
:mod:`evdepth.eval.disparity_metrics`). A table renders as fixed-width text (the terminal) or Markdown (the
MLflow artifact), and as a JSON-ready dict (``eval.json``). A cell without a figure (e.g. no frame had
events) shows ``-`` / ``null``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from evdepth.eval.depth_metrics import cutoff_name
from evdepth.eval.disparity_metrics import PE_THRESHOLDS
from evdepth.eval.evaluate import EvalResult

#: Table 2's scale rules in the paper's order, with their row labels (each names its rule).
SCALE_MODE_LABELS: dict[str, str] = {
    "best": "best: one factor for all frames, grid-searched",
    "approx": "approx.: training-split median ratio",
    "city": "per-city: the authors' fixed factor per city",
    "median": "median: per frame",
}
#: Table 2's columns: (metric key suffix, header).
DISPARITY_COLUMNS: tuple[tuple[str, str], ...] = (
    *((f"{cutoff_name(t)}pe", f"{cutoff_name(t)}PE [%]") for t in PE_THRESHOLDS),
    ("mae", "MAE [px]"),
    ("rmse", "RMSE [px]"),
)
MODEL_LABEL = "model"
BASELINE_LABEL = "constant depth"
#: Table 1's pixel sets: (metric key suffix, row label).
PIXEL_SET_LABELS: tuple[tuple[str, str], ...] = (("events", "masked by events"), ("dense", "dense"))
#: Table 1's column group of all frames.
POOLED = "all frames"
#: The paper's Table 1 (MAE [m] at 10 / 20 / 30 m): row label -> {sequence: (10, 20, 30)}.
PUBLISHED_TABLE1: dict[str, dict[str, tuple[float, float, float]]] = {
    "published: Zhu et al. 2023, with frames (reference)": {
        "outdoor_day1": (1.40, 2.07, 2.65),
        "outdoor_night1": (2.18, 2.70, 3.64),
    },
    "published: Zhu et al. 2023": {"outdoor_day1": (3.90, 3.79, 4.89), "outdoor_night1": (5.55, 4.57, 5.72)},
    "published: Zhu et al. 2019": {"outdoor_day1": (2.72, 3.84, 4.40), "outdoor_night1": (3.13, 4.02, 4.89)},
    "published: the paper, masked by events": {
        "outdoor_day1": (2.25, 3.36, 4.23),
        "outdoor_night1": (3.25, 3.83, 4.50),
    },
    "published: the paper, dense": {"outdoor_day1": (1.96, 2.67, 3.29), "outdoor_night1": (2.92, 3.56, 4.28)},
}
#: The cutoffs [m] of the paper's Table 1 columns.
PUBLISHED_CUTOFFS: tuple[float, float, float] = (10.0, 20.0, 30.0)
#: The paper's Table 2 (DSEC test set): (scale rule, method, 1PE, 2PE, MAE, RMSE).
PUBLISHED_TABLE2: tuple[tuple[str, str, float, float, float, float], ...] = (
    ("published: supervised stereo", "Cho et al. 2025", 8.966, 2.345, 0.501, 1.175),
    ("published: supervised stereo", "DSEC baseline", 10.92, 2.905, 0.576, 1.381),
    ("published: best", "the paper", 82.64, 66.57, 4.583, 5.937),
    ("published: approx.", "the paper", 84.92, 70.47, 4.946, 6.274),
)
#: Decimals of every figure in a rendered table.
DECIMALS = 3
MISSING = "-"


@dataclass
class Table:
    """A titled table: ``columns`` headers, ``rows`` of cells (str labels, float figures or None)."""

    title: str
    columns: list[str]
    rows: list[list[str | float | None]]
    notes: list[str] = field(default_factory=list)

    def _cells(self) -> list[list[str]]:
        def cell(value: str | float | None) -> str:
            if value is None:
                return MISSING
            return value if isinstance(value, str) else f"{value:.{DECIMALS}f}"

        return [[cell(v) for v in row] for row in self.rows]

    def to_text(self) -> str:
        """Fixed-width text: title, header, rule, rows (labels left-, figures right-aligned), notes."""
        cells = self._cells()
        widths = [max(len(c), *(len(r[i]) for r in cells)) for i, c in enumerate(self.columns)]

        def line(values: Sequence[str], raw: Sequence[str | float | None] | None = None) -> str:
            parts = []
            for i, v in enumerate(values):
                text_cell = raw is not None and isinstance(raw[i], str)
                parts.append(v.ljust(widths[i]) if (raw is None or text_cell) else v.rjust(widths[i]))
            return "  ".join(parts).rstrip()

        header = line(self.columns)
        body = [line(c, r) for c, r in zip(cells, self.rows, strict=True)]
        return "\n".join([self.title, header, "-" * len(header), *body, *self.notes])

    def to_markdown(self) -> str:
        """A Markdown section: ``### title``, a pipe table, notes as a list."""
        lines = [f"### {self.title}", "", "| " + " | ".join(self.columns) + " |"]
        lines.append("|" + "|".join("---" for _ in self.columns) + "|")
        lines += ["| " + " | ".join(row) + " |" for row in self._cells()]
        if self.notes:
            lines += ["", *(f"- {n}" for n in self.notes)]
        return "\n".join(lines)

    def as_dict(self) -> dict:
        """JSON-ready: ``title``, ``columns``, ``rows`` (None for a missing figure), ``notes``."""
        return {"title": self.title, "columns": self.columns, "rows": self.rows, "notes": self.notes}


def _published_table1(sequence: str, cutoff: float) -> dict[str, float]:
    """The paper's Table 1 figures (row label -> MAE) of ``sequence`` at ``cutoff`` (none elsewhere)."""
    if cutoff not in PUBLISHED_CUTOFFS:
        return {}
    i = PUBLISHED_CUTOFFS.index(cutoff)
    return {label: rows[sequence][i] for label, rows in PUBLISHED_TABLE1.items() if sequence in rows}


def depth_table(result: EvalResult, cutoffs: Sequence[float]) -> Table | None:
    """Table 1 (MVSEC layout, module docstring) of ``result``; None when no frame had GT depth."""
    if not any(f"mae_{cutoff_name(c)}_dense" in result.metrics for c in cutoffs):
        return None
    groups = [
        (name, result.per_sequence[name], result.per_sequence_baseline.get(name, {}))
        for name in result.per_sequence
    ]
    if len(groups) != 1:
        groups.append((POOLED, result.metrics, result.baseline))
    columns = ["method", "pixels"]
    for name, _, _ in groups:
        columns += [f"{name} {cutoff_name(c)} m" for c in cutoffs]
    rows: list[list[str | float | None]] = []
    for label, figures_of in ((MODEL_LABEL, 1), (BASELINE_LABEL, 2)):
        for key, pixels in PIXEL_SET_LABELS:
            row: list[str | float | None] = [label, pixels]
            for group in groups:
                row += [group[figures_of].get(f"mae_{cutoff_name(c)}_{key}") for c in cutoffs]
            rows.append(row)
    for label in PUBLISHED_TABLE1:
        row = [label, "dense" if label.endswith("dense") else "masked by events"]
        for name, _, _ in groups:
            row += [_published_table1(name, float(c)).get(label) for c in cutoffs]
        if any(isinstance(v, float) for v in row[2:]):
            rows.append(row)
    frames = ", ".join(f"{name} {n}" for name, n in result.per_sequence_frames.items())
    title = (
        f"Table 1: depth MAE [m], per-frame median scaling ({result.n_frames} frames with GT"
        + (f": {frames}" if frames else "")
        + f"; {result.n_skipped} edges without)"
    )
    notes = ["published rows: the paper's Table 1 (its sequences only; '-' elsewhere)"]
    return Table(title, columns, rows, notes)


def _scale_rule(mode: str, figures: dict[str, float], city_scales: dict[str, float] | None) -> str:
    """The row label of scale rule ``mode``, with its factor(s) where they are one number or a list."""
    label = SCALE_MODE_LABELS[mode]
    if mode == "approx" and figures.get("disp_approx_scale") is not None:
        label += f" {figures['disp_approx_scale']:.6g}"
    if mode == "city" and city_scales:
        label += " (" + ", ".join(f"{k} {v:g}" for k, v in city_scales.items()) + ")"
    return label


def disparity_table(result: EvalResult, city_scales: dict[str, float] | None = None) -> Table | None:
    """Table 2 (DSEC layout, module docstring) of ``result``; None when no frame was scored as disparity.

    ``city_scales`` (the factors of the per-city rule) only label its row."""
    modes = [m for m in SCALE_MODE_LABELS if f"disp_{m}_mae" in result.metrics]
    if not modes:
        return None
    columns = ["scale rule", "method", *(header for _, header in DISPARITY_COLUMNS), "factor"]
    rows: list[list[str | float | None]] = []
    for mode in modes:
        for label, figures in ((MODEL_LABEL, result.metrics), (BASELINE_LABEL, result.baseline)):
            if f"disp_{mode}_mae" not in figures:
                continue
            cells = [figures.get(f"disp_{mode}_{key}") for key, _ in DISPARITY_COLUMNS]
            rule = _scale_rule(mode, result.metrics, city_scales)
            rows.append([rule, label, *cells, figures.get(f"disp_{mode}_scale")])
    for rule, method, *figures in PUBLISHED_TABLE2:
        rows.append([rule, method, *figures, None])
    notes = list(result.notes)
    if "disp_ratio_estimate" in result.metrics:
        notes.append(
            f"approx. ratio estimated on these frames: {result.metrics['disp_ratio_estimate']:.6g} "
            "(on the training split: pass it as disparity.approx_ratio=<value>)"
        )
    notes.append("published rows: the paper's Table 2, the DSEC benchmark's test set (not these frames)")
    title = (
        f"Table 2: disparity ({result.n_disparity_frames} frames; factor: the rule's scale, mean over frames "
        "for median and per-city)"
    )
    return Table(title, columns, rows, notes)


def paper_tables(
    result: EvalResult, cutoffs: Sequence[float], city_scales: dict[str, float] | None = None
) -> list[Table]:
    """The tables ``result`` has figures for, in the paper's order (Table 1, Table 2)."""
    tables = (depth_table(result, cutoffs), disparity_table(result, city_scales))
    return [t for t in tables if t is not None]


def tables_markdown(tables: Sequence[Table]) -> str:
    """All ``tables`` as one Markdown document (the MLflow artifact)."""
    return "\n\n".join(t.to_markdown() for t in tables) + "\n"
