"""Depth and disparity metrics of scale-ambiguous monocular predictions (docs/design.md §8).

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

Disparity (:func:`disparity_metrics`, DSEC), per frame over the valid GT pixels, after scaling the
prediction by one of three scales: ``"median"`` (per frame, as above), ``"approx"`` (one given ratio, e.g.
estimated on the training set) or ``"best"`` (grid search for the scale of least MAE). Metrics: ``mae`` and
``rmse`` [px], ``1pe`` / ``2pe`` = percentage of pixels with absolute error > 1 / > 2 px, and ``scale``.

Dataset figures are means over frames of the per-frame values (:class:`MetricAccumulator`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from evdepth.errors import input_error

#: Depth cutoffs [m] of docs/design.md §8.
DEFAULT_CUTOFFS: tuple[float, ...] = (10.0, 20.0, 30.0)
#: Error thresholds [px] of the nPE disparity metrics.
PE_THRESHOLDS: tuple[float, ...] = (1.0, 2.0)
#: The disparity scale modes.
DISPARITY_SCALES: tuple[str, ...] = ("median", "approx", "best")
#: Default "best" grid: factors relative to the frame's median scale, geometric from 1/4 to 4.
DEFAULT_SCALE_GRID = np.geomspace(0.25, 4.0, 801)
#: The two pixel sets of the depth metrics.
PIXEL_SETS: tuple[str, ...] = ("events", "dense")


def _array(value: object, name: str, source: str) -> np.ndarray:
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
    pred = _array(pred, "pred", source)
    gt = _array(gt, "gt", source)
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
    gt = _array(gt, "gt", "constant_depth_baseline")
    out = depth_metrics(np.ones_like(gt), gt, event_mask, cutoffs, max_depth)
    out.pop("scale", None)
    return out


def grid_search_scale(pred: object, gt: object, valid: object, grid: Iterable[float]) -> float:
    """The scale in ``grid`` minimising the mean ``|s * pred - gt|`` over ``valid`` (first one on ties).

    Arrays may have any (common) shape, so one scale can be searched over many stacked frames.
    """
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    grid = np.asarray(list(grid), dtype=np.float64)
    if grid.ndim != 1 or grid.size == 0 or not np.all(np.isfinite(grid)):
        raise input_error("grid_search_scale", "grid", "a non-empty 1-D list of finite scales", grid.shape)
    if not np.any(valid):
        raise input_error("grid_search_scale", "valid", "at least one valid pixel", "none")
    p, g = pred[valid], gt[valid]
    # Chunks of the grid bound the (chunk, N) error matrix.
    chunk = max(1, (1 << 22) // max(1, p.size))
    mae = np.concatenate(
        [
            np.abs(grid[i : i + chunk, None] * p[None] - g[None]).mean(axis=1)
            for i in range(0, grid.size, chunk)
        ]
    )
    return float(grid[int(np.argmin(mae))])


def disparity_metrics(
    pred: object,
    gt: object,
    valid: object | None = None,
    scale: str = "median",
    ratio: float | None = None,
    grid: Iterable[float] | None = None,
) -> dict[str, float]:
    """Scaled disparity errors of one frame (DSEC convention).

    Args:
        pred: (H, W) predicted disparity (any scale) [px]; torch or numpy.
        gt: (H, W) GT disparity [px].
        valid: (H, W) bool mask of pixels with GT; default: finite ``gt > 0``.
        scale: ``"median"`` (per-frame median ratio), ``"approx"`` (multiply by ``ratio``) or ``"best"``
            (the scale of ``grid`` with the least MAE).
        ratio: the fixed scale of ``"approx"`` (required there, ignored otherwise).
        grid: for ``"best"``: absolute scales to search; default :data:`DEFAULT_SCALE_GRID` times the
            frame's median scale (a 0.35 % step from 1/4 to 4 times it).

    Returns:
        ``mae``, ``rmse`` [px], ``1pe``, ``2pe`` [% of valid pixels] and ``scale``; ``{}`` without valid GT.
    """
    source = "disparity_metrics"
    pred = _array(pred, "pred", source)
    gt = _array(gt, "gt", source)
    if pred.shape != gt.shape:
        raise input_error(source, "pred", f"shape {gt.shape} like gt", pred.shape)
    finite_gt = np.isfinite(gt)
    if valid is None:
        valid = finite_gt & (gt > 0)
    else:
        valid = np.asarray(valid.detach().cpu() if hasattr(valid, "detach") else valid, dtype=bool)
        if valid.shape != gt.shape:
            raise input_error(source, "valid", f"shape {gt.shape} like gt", valid.shape)
        valid = valid & finite_gt
    if scale not in DISPARITY_SCALES:
        raise input_error(source, "scale", f"one of {list(DISPARITY_SCALES)}", repr(scale))
    if scale == "approx" and (ratio is None or not np.isfinite(ratio) or ratio <= 0):
        raise input_error(source, "ratio", "a positive finite scale for scale='approx'", ratio)
    if not np.any(valid):
        return {}
    if not np.all(np.isfinite(pred[valid])):
        raise input_error(source, "pred", "finite predictions on valid pixels", "NaN or inf")
    if scale == "median":
        s = median_scale(pred, gt, valid)
    elif scale == "approx":
        s = float(ratio)
    else:
        candidates = DEFAULT_SCALE_GRID * median_scale(pred, gt, valid) if grid is None else grid
        s = grid_search_scale(pred, gt, valid, candidates)
    err = np.abs(s * pred[valid] - gt[valid])
    out = {"mae": float(err.mean()), "rmse": float(np.sqrt((err**2).mean()))}
    for t in PE_THRESHOLDS:
        out[f"{cutoff_name(t)}pe"] = float(100.0 * (err > t).mean())
    out["scale"] = s
    return out


def disparity_from_depth(depth: object, focal_baseline: float) -> np.ndarray:
    """Stereo disparity [px] ``focal_baseline / depth`` of an (H, W) depth map [m]; 0 where depth is invalid.

    ``focal_baseline`` = focal length [px] x stereo baseline [m] of the rectified pair (DSEC: ``fx * b``).
    """
    if not (isinstance(focal_baseline, int | float) and np.isfinite(focal_baseline) and focal_baseline > 0):
        raise input_error(
            "disparity_from_depth", "focal_baseline", "a positive focal x baseline [px m]", focal_baseline
        )
    depth = _array(depth, "depth", "disparity_from_depth")
    out = np.zeros_like(depth)
    valid = np.isfinite(depth) & (depth > 0)
    out[valid] = float(focal_baseline) / depth[valid]
    return out


def depth_disparity_metrics(
    pred_depth: object,
    gt_depth: object,
    focal_baseline: float,
    scales: Sequence[str] = ("median", "best"),
    ratio: float | None = None,
    constant: bool = False,
) -> dict[str, float]:
    """:func:`disparity_metrics` of a depth prediction against GT depth, in the disparity domain (DSEC).

    The GT disparity is ``focal_baseline / gt_depth``; the predicted disparity is ``1 / pred_depth`` (its
    scale is unknown anyway and set by each of ``scales``). Keys ``disp_{scale}_{mae|rmse|1pe|2pe|scale}``.
    ``constant=True`` scores a constant prediction instead (the baseline; ``"approx"`` is left out there,
    since a ratio estimated for a network means nothing for a constant).
    """
    gt = disparity_from_depth(gt_depth, focal_baseline)
    valid = gt > 0
    pred = _array(pred_depth, "pred_depth", "depth_disparity_metrics")
    if constant:
        inverse = np.ones_like(gt)
    else:
        inverse = np.zeros_like(pred)
        if np.any(valid & ~(pred > 0)):
            raise input_error(
                "depth_disparity_metrics", "pred_depth", "positive depth on valid pixels", "depth <= 0 or NaN"
            )
        inverse[valid] = 1.0 / pred[valid]
    out: dict[str, float] = {}
    for scale in scales:
        if constant and scale == "approx":
            continue
        m = disparity_metrics(inverse, gt, valid, scale=scale, ratio=ratio)
        out.update({f"disp_{scale}_{k}": v for k, v in m.items() if not (constant and k == "scale")})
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
