"""Present an :class:`~evdepth.eval.evaluate.EvalResult`: a text table and a JSON document (atomic write)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from evdepth.atomic import atomic_path
from evdepth.eval.evaluate import EvalResult


def _unit(key: str) -> str:
    """Unit of a reported key: m (depth errors), px (disparity errors), % (nPE), x (scales), - (ratios)."""
    if key.endswith(("scale", "ratio_estimate")):
        return "x"
    if key.endswith("pe"):
        return "%"
    if key.startswith("disp_"):
        return "px"
    if key.startswith(("mae_", "rmse")):
        return "m"
    return "-"


def format_table(result: EvalResult) -> str:
    """A fixed-width table: one row per metric, columns model / constant-depth & zero-flow baseline / GT flow.

    Lower is better for every row except ``scale`` (the mean median-scaling factor, for information).
    """
    keys = list(result.metrics) + [k for k in result.baseline if k not in result.metrics]
    has_ref = bool(result.reference)
    width = max([len("metric"), *map(len, keys)])
    header = f"{'metric':<{width}} {'unit':>4} {'model':>10} {'baseline':>10}"
    header += f" {'GT flow':>10}" if has_ref else ""
    lines = [header, "-" * len(header)]

    def cell(d: dict[str, float], k: str) -> str:
        return f"{d[k]:>10.4f}" if k in d else f"{'':>10}"

    for k in keys:
        row = f"{k:<{width}} {_unit(k):>4} {cell(result.metrics, k)} {cell(result.baseline, k)}"
        lines.append(row + (f" {cell(result.reference, k)}" if has_ref else ""))
    lines.append(
        f"frames with GT depth: {result.n_frames} (without: {result.n_skipped}); "
        f"CM/RSAT windows: {result.n_windows}"
    )
    lines.append(
        "baseline: constant depth (median-scaled) and zero flow (RSAT 1 by definition); lower is better"
    )
    lines += result.notes
    return "\n".join(lines)


def result_document(result: EvalResult, **info: object) -> dict:
    """The JSON-ready summary of ``result`` plus any ``info`` (checkpoint, run id, dataset, ...)."""
    return {
        **info,
        "metrics": result.metrics,
        "baseline": result.baseline,
        "reference_gt_flow": result.reference,
        "n_frames": result.n_frames,
        "n_skipped": result.n_skipped,
        "n_windows": result.n_windows,
        "n_disparity_frames": result.n_disparity_frames,
        "frames_per_metric": result.counts,
        "per_sequence": result.per_sequence,
        "per_sequence_baseline": result.per_sequence_baseline,
        "per_sequence_frames": result.per_sequence_frames,
        "notes": result.notes,
        "images": sorted(result.images),
    }


def write_json(path: str | os.PathLike, document: dict) -> Path:
    """Write ``document`` as indented JSON to ``path`` atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(document, indent=2, sort_keys=False, allow_nan=False) + "\n")
    return path
