"""Evaluation (docs/design.md §8): depth / disparity metrics, the evaluation loop over held-out sequences.

- :mod:`evdepth.eval.metrics`: per-frame depth and disparity metrics, the constant-depth baseline, the
  per-dataset accumulator (numpy only);
- :mod:`evdepth.eval.evaluate`: :func:`evaluate_sequences` -> :class:`EvalResult`;
- :mod:`evdepth.eval.images`: the pictures of an evaluated window;
- :mod:`evdepth.eval.weights`: network weights from a checkpoint or state_dict file;
- :mod:`evdepth.eval.report`: text table and JSON summary;
- :mod:`evdepth.eval.runs`: MLflow (checkpoint download, logging the evaluation back); imports mlflow,
  so it is not imported here.
"""

from evdepth.eval.evaluate import EvalResult, evaluate_sequences
from evdepth.eval.metrics import (
    MetricAccumulator,
    constant_depth_baseline,
    depth_disparity_metrics,
    depth_metrics,
    disparity_metrics,
    median_scale,
)

__all__ = [
    "EvalResult",
    "MetricAccumulator",
    "constant_depth_baseline",
    "depth_disparity_metrics",
    "depth_metrics",
    "disparity_metrics",
    "evaluate_sequences",
    "median_scale",
]
