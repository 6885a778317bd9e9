"""Evaluation (docs/design.md §8): depth / disparity metrics, the evaluation loop over held-out sequences,
the paper's tables, the DSEC submission.

- :mod:`evdepth.eval.depth_metrics`: per-frame depth metrics, the constant-depth baseline, the per-dataset
  accumulator (numpy only);
- :mod:`evdepth.eval.disparity_metrics`: per-frame disparity metrics and the dataset's scale modes (DSEC,
  numpy only);
- :mod:`evdepth.eval.evaluate`: :func:`evaluate_sequences` -> :class:`EvalResult`;
- :mod:`evdepth.eval.protocol`: how an evaluation scores (:class:`EvalSettings`) and a training run's
  held-out evaluation read from its config (``run_protocol``), shared by training and ``evdepth-eval``;
- :mod:`evdepth.eval.images`: the pictures of an evaluated window;
- :mod:`evdepth.eval.weights`: network weights from a checkpoint or state_dict file;
- :mod:`evdepth.eval.result_report`: text table and JSON summary;
- :mod:`evdepth.eval.tables`: the paper's Table 1 (depth MAE per cutoff) and Table 2 (disparity per scale
  mode) as text, Markdown and JSON;
- :mod:`evdepth.eval.submission`: the DSEC disparity benchmark PNGs;
- :mod:`evdepth.eval.runs`: MLflow (checkpoint download, logging the evaluation back); imports mlflow,
  so it is not imported here.
"""

from evdepth.eval.depth_metrics import MetricAccumulator, constant_depth_baseline, depth_metrics, median_scale
from evdepth.eval.disparity_metrics import BestScaleSearch, DisparityAccumulator, ScaleGrid, disparity_metrics
from evdepth.eval.evaluate import EvalResult, evaluate_sequences
from evdepth.eval.protocol import EvalSettings

__all__ = [
    "BestScaleSearch",
    "DisparityAccumulator",
    "EvalResult",
    "EvalSettings",
    "MetricAccumulator",
    "ScaleGrid",
    "constant_depth_baseline",
    "depth_metrics",
    "disparity_metrics",
    "evaluate_sequences",
    "median_scale",
]
