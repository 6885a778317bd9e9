"""Depth metrics of scale-ambiguous monocular predictions (docs/design.md §8); the disparity metrics of
DSEC are :mod:`evdepth.eval.disparity_metrics`.

Pure numpy (torch tensors are accepted and converted); no hydra, no mlflow.

Depth (:func:`depth_metrics`), per frame, with ``pred`` and ``gt`` (H, W) in metres, ``gt == 0`` (or
non-finite) marking pixels without ground truth:

1. *valid* pixels V = finite ``gt > 0`` (optionally also ``gt <= max_depth``).
2. Median scaling: ``s = median(gt[V]) / median(pred[V])`` and ``p = s * pred`` (monocular depth is only
   known up to scale; one scale per frame).
3. Two pixel sets per metric: *dense* = V, *events* = V and pixels with >= 1 event in the bin
   (``event_mask``).
4. ``mae_{c}_{set}`` = mean ``|p - gt|`` over the pixels of the set with ``gt <= c`` [m], for every cutoff c;
   ``abs_rel_events`` = mean ``|p - gt| / gt`` and ``rmse_events`` = ``sqrt(mean (p - gt)^2)`` [m] over the
   whole events set (no cutoff); ``abs_rel`` and ``rmse`` the same over the whole dense set.
   A metric whose pixel set is empty in this frame is left out of the returned dict (never NaN), so the
   dataset mean (:class:`MetricAccumulator`) averages each metric over the frames where it is defined.

Dataset figures are means over frames of the per-frame values (:class:`MetricAccumulator`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from evdepth.errors import input_error

#: Depth cutoffs [m] of docs/design.md §8.
DEFAULT_CUTOFFS: tuple[float, ...] = (10.0, 20.0, 30.0)
#: The two pixel sets of the depth metrics.
PIXEL_SETS: tuple[str, ...] = ("events", "dense")


def frame_array(value: object, name: str, source: str) -> np.ndarray:
    """(H, W) float64 numpy array of a torch tensor or array-like (argument ``name`` of ``source``)."""
    if hasattr(value, "detach"):  # torch tensor
        value = value.detach().cpu().numpy()
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 2:
        raise input_error(source, name, "an (H, W) array", f"shape {arr.shape}")
    return arr


def _event_mask(event_mask: object, shape: tuple[int, int], source: str) -> np.ndarray:
    """Pixels with >= 1 event: from an (H, W) mask / count map or a (2, H, W) count frame."""
    if hasattr(event_mask, "detach"):
        event_mask = event_mask.detach().cpu().numpy()
    m = np.asarray(event_mask)
    if m.ndim == 3 and m.shape[0] == 2:
        m = m.sum(axis=0)
    if m.shape != shape:
        raise input_error(
            source,
            "event_mask",
            f"shape {shape} (or (2, {shape[0]}, {shape[1]}) counts)",
            f"shape {np.asarray(event_mask).shape}",
        )
    return np.asarray(m > 0)


def cutoff_name(cutoff: float) -> str:
    """Key fragment of a cutoff: ``10.0 -> "10"``, ``12.5 -> "12.5"``."""
    c = float(cutoff)
    return str(int(c)) if c.is_integer() else f"{c:g}"


def _whole_set_key(metric: str, pixel_set: str) -> str:
    # The dense AbsRel / RMSE are the headline figures: plain "abs_rel" / "rmse".
    return metric if pixel_set == "dense" else f"{metric}_{pixel_set}"


def depth_metric_keys(cutoffs: Sequence[float] = DEFAULT_CUTOFFS) -> list[str]:
    """Every key :func:`depth_metrics` can return, in its order (``scale`` last)."""
    keys = [f"mae_{cutoff_name(c)}_{s}" for c in cutoffs for s in PIXEL_SETS]
    return keys + [_whole_set_key(m, s) for s in PIXEL_SETS for m in ("abs_rel", "rmse")] + ["scale"]


def median_scale(pred: object, gt: object, valid: object) -> float:
    """``median(gt[valid]) / median(pred[valid])``, the per-frame scale of docs/design.md §8.

    Args:
        pred, gt: arrays of one shape (depth in metres or disparity in pixels).
        valid: boolean array of that shape; must select at least one pixel.

    Raises:
        EvdepthInputError: no valid pixel, non-finite prediction on a valid pixel, or a median prediction
            that is not positive (the scale would be infinite or negative).
    """
    pred = np.asarray(pred.detach().cpu() if hasattr(pred, "detach") else pred, dtype=np.float64)
    gt = np.asarray(gt.detach().cpu() if hasattr(gt, "detach") else gt, dtype=np.float64)
    valid = np.asarray(valid.detach().cpu() if hasattr(valid, "detach") else valid, dtype=bool)
    if not (pred.shape == gt.shape == valid.shape):
        raise input_error(
            "median_scale", "pred/gt/valid", "arrays of one shape", f"{pred.shape}, {gt.shape}, {valid.shape}"
        )
    if not np.any(valid):
        raise input_error("median_scale", "valid", "at least one valid pixel", "none")
    p = pred[valid]
    if not np.all(np.isfinite(p)):
        raise input_error("median_scale", "pred", "finite predictions on valid pixels", "NaN or inf")
    med = float(np.median(p))
    if not med > 0:
        raise input_error("median_scale", "pred", "a positive median prediction on valid pixels", med)
    return float(np.median(gt[valid])) / med


def depth_metrics(
    pred: object,
    gt: object,
    event_mask: object | None = None,
    cutoffs: Sequence[float] = DEFAULT_CUTOFFS,
    max_depth: float | None = None,
) -> dict[str, float]:
    """Median-scaled depth errors of one frame (module docstring for the exact definitions).

    Args:
        pred: (H, W) predicted depth (any positive scale; torch or numpy).
        gt: (H, W) GT depth [m]; 0 or non-finite = invalid.
        event_mask: pixels with >= 1 event in the bin: (H, W) bool / counts, or the (2, H, W) count frame;
            None = no event-masked metrics.
        cutoffs: MAE cutoffs [m] (pixels with ``gt <= cutoff``).
        max_depth: if given, pixels with ``gt > max_depth`` are not valid (scale and every metric).

    Returns:
        ``mae_{c}_{events|dense}`` [m], ``abs_rel_events``, ``rmse_events`` [m], ``abs_rel``, ``rmse`` [m]
        (dense) and
        ``scale`` (the median scale s), each only where its pixel set is non-empty; ``{}`` when the frame
        has no valid GT pixel.
    """
    source = "depth_metrics"
    pred = frame_array(pred, "pred", source)
    gt = frame_array(gt, "gt", source)
    if pred.shape != gt.shape:
        raise input_error(source, "pred", f"shape {gt.shape} like gt", pred.shape)
    valid = np.isfinite(gt) & (gt > 0)
    if max_depth is not None:
        valid &= gt <= float(max_depth)
    if not np.any(valid):
        return {}
    s = median_scale(pred, gt, valid)
    err = np.abs(s * pred - gt)
    sets = {"dense": valid}
    if event_mask is not None:
        sets["events"] = valid & _event_mask(event_mask, gt.shape, source)
    out: dict[str, float] = {}
    for c in cutoffs:
        for name in PIXEL_SETS:
            if name in sets:
                sel = sets[name] & (gt <= float(c))
                if np.any(sel):
                    out[f"mae_{cutoff_name(c)}_{name}"] = float(err[sel].mean())
    for name in PIXEL_SETS:
        if name in sets and np.any(sets[name]):
            sel = sets[name]
            out[_whole_set_key("abs_rel", name)] = float((err[sel] / gt[sel]).mean())
            out[_whole_set_key("rmse", name)] = float(np.sqrt((err[sel] ** 2).mean()))
    out["scale"] = s
    return out


def constant_depth_baseline(
    gt: object,
    event_mask: object | None = None,
    cutoffs: Sequence[float] = DEFAULT_CUTOFFS,
    max_depth: float | None = None,
) -> dict[str, float]:
    """:func:`depth_metrics` of a constant prediction, the reference any useful model must beat.

    Median scaling maps every constant to ``median(gt[valid])``, so this is the error of predicting the
    frame's median GT depth everywhere (the ``scale`` key is left out: it is meaningless here).
    """
    gt = frame_array(gt, "gt", "constant_depth_baseline")
    out = depth_metrics(np.ones_like(gt), gt, event_mask, cutoffs, max_depth)
    out.pop("scale", None)
    return out


class MetricAccumulator:
    """Mean of per-frame metric dicts over a dataset.

    ``add(metrics)`` takes one frame's dict; an empty dict (or None) is a frame without valid GT: it is
    counted in :attr:`skipped` and contributes nothing. Each key is averaged over the frames that have it
    (a frame without events has no ``*_events`` keys, for instance); :meth:`counts` says over how many.
    Values must be finite (a NaN would poison the mean silently).
    """

    def __init__(self) -> None:
        self._sums: dict[str, float] = {}
        self._counts: dict[str, int] = {}
        self.frames = 0  # frames added with at least one metric
        self.skipped = 0  # frames added without any metric (no valid GT)

    def add(self, metrics: Mapping[str, float] | None) -> None:
        if not metrics:
            self.skipped += 1
            return
        for key, value in metrics.items():
            value = float(value)
            if not np.isfinite(value):
                raise input_error("MetricAccumulator.add", key, "a finite metric value", value)
            self._sums[key] = self._sums.get(key, 0.0) + value
            self._counts[key] = self._counts.get(key, 0) + 1
        self.frames += 1

    def mean(self) -> dict[str, float]:
        """Per-key mean over the frames that have the key, in first-seen key order."""
        return {k: self._sums[k] / self._counts[k] for k in self._sums}

    def counts(self) -> dict[str, int]:
        """Per-key number of frames averaged."""
        return dict(self._counts)
