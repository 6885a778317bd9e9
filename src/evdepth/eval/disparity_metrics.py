"""Disparity metrics of scale-ambiguous monocular predictions (DSEC, the paper's Table 2; docs/design.md §8).

Pure numpy (torch tensors are accepted and converted); no hydra, no mlflow.

Over the valid GT pixels of each frame: GT disparity ``focal_baseline / gt_depth`` [px], predicted
disparity ``1 / pred_depth`` times the scale of a mode: ``"median"`` (per frame,
:func:`~evdepth.eval.depth_metrics.median_scale`), ``"approx"`` (one given ratio, estimated on the training
split as the median of the per-frame median scales, ``disp_ratio_estimate``) or ``"best"`` (ONE factor for
the whole evaluation set, grid-searched for the least mean MAE: :class:`BestScaleSearch`). Metrics: ``mae``
and ``rmse`` [px], ``1pe`` / ``2pe`` = percentage of pixels with absolute error > 1 / > 2 px.
:class:`DisparityAccumulator` gathers all modes over a dataset.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from evdepth.checks import check_int, check_positive
from evdepth.errors import input_error
from evdepth.eval.depth_metrics import MetricAccumulator, cutoff_name, frame_array, median_scale

#: Error thresholds [px] of the nPE disparity metrics.
PE_THRESHOLDS: tuple[float, ...] = (1.0, 2.0)
#: The disparity scale modes.
DISPARITY_SCALES: tuple[str, ...] = ("median", "approx", "best")


@dataclass(frozen=True)
class ScaleGrid:
    """The scales searched by the ``"best"`` disparity mode: ``geomspace(low, high, steps)``.

    Absolute factors multiplying the predicted disparity (``1 / depth`` of the network, any scale), so the
    range must cover ``focal_baseline x`` (true depth / predicted depth); the step ratio is
    ``(high / low) ** (1 / (steps - 1))``. Config: ``disparity.best_grid`` of ``evdepth-eval``.
    """

    low: float
    high: float
    steps: int

    def __post_init__(self) -> None:
        source = "disparity.best_grid"
        low = check_positive(source, "low", self.low)
        high = check_positive(source, "high", self.high)
        if not high > low:
            raise input_error(source, "high", f"a scale above low = {low}", high)
        check_int(source, "steps", self.steps, low=2)

    def values(self) -> np.ndarray:
        """(steps,) float64 scales, geometric from ``low`` to ``high``."""
        return np.geomspace(float(self.low), float(self.high), int(self.steps))


def _pe_key(threshold: float) -> str:
    return f"{cutoff_name(threshold)}pe"


def disparity_errors(pred: np.ndarray, gt: np.ndarray, scale: float) -> dict[str, float]:
    """``mae``, ``rmse`` [px] and ``1pe``, ``2pe`` [%] of ``scale * pred`` against ``gt``.

    Args:
        pred, gt: (N,) disparities [px] of the valid pixels of one frame (N >= 1).
        scale: the factor applied to ``pred``.
    """
    err = np.abs(float(scale) * np.asarray(pred, np.float64) - np.asarray(gt, np.float64))
    out = {"mae": float(err.mean()), "rmse": float(np.sqrt((err**2).mean()))}
    for t in PE_THRESHOLDS:
        out[_pe_key(t)] = float(100.0 * (err > t).mean())
    return out


def _valid_disparity(pred: object, gt: object, valid: object | None, source: str) -> tuple[np.ndarray, ...]:
    """(N,) predicted and GT disparities of the valid pixels (default valid: finite ``gt > 0``)."""
    pred = frame_array(pred, "pred", source)
    gt = frame_array(gt, "gt", source)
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
    if not np.all(np.isfinite(pred[valid])):
        raise input_error(source, "pred", "finite predictions on valid pixels", "NaN or inf")
    return pred[valid], gt[valid]


def disparity_metrics(
    pred: object,
    gt: object,
    valid: object | None = None,
    scale: str = "median",
    ratio: float | None = None,
) -> dict[str, float]:
    """Scaled disparity errors of one frame (DSEC convention), for the per-frame scale modes.

    Args:
        pred: (H, W) predicted disparity (any scale) [px]; torch or numpy.
        gt: (H, W) GT disparity [px].
        valid: (H, W) bool mask of pixels with GT; default: finite ``gt > 0``.
        scale: ``"median"`` (per-frame median ratio) or ``"approx"`` (multiply by ``ratio``). ``"best"`` is
            one factor for a whole evaluation set, not a per-frame figure: :class:`BestScaleSearch`.
        ratio: the fixed scale of ``"approx"`` (required there, ignored otherwise).

    Returns:
        ``mae``, ``rmse`` [px], ``1pe``, ``2pe`` [% of valid pixels] and ``scale``; ``{}`` without valid GT.
    """
    source = "disparity_metrics"
    if scale == "best":
        raise input_error(
            source,
            "scale",
            "'median' or 'approx' per frame ('best' is one factor: BestScaleSearch)",
            "'best'",
        )
    if scale not in DISPARITY_SCALES:
        raise input_error(source, "scale", f"one of {list(DISPARITY_SCALES)}", repr(scale))
    if scale == "approx" and (ratio is None or not np.isfinite(ratio) or ratio <= 0):
        raise input_error(source, "ratio", "a positive finite scale for scale='approx'", ratio)
    p, g = _valid_disparity(pred, gt, valid, source)
    if p.size == 0:
        return {}
    s = median_scale(p, g, np.ones(p.shape, bool)) if scale == "median" else float(ratio)
    return {**disparity_errors(p, g, s), "scale": s}


def disparity_from_depth(depth: object, focal_baseline: float) -> np.ndarray:
    """Stereo disparity [px] ``focal_baseline / depth`` of an (H, W) depth map [m]; 0 where depth is invalid.

    ``focal_baseline`` = focal length [px] x stereo baseline [m] of the rectified pair (DSEC: ``fx * b``).
    """
    if not (isinstance(focal_baseline, int | float) and np.isfinite(focal_baseline) and focal_baseline > 0):
        raise input_error(
            "disparity_from_depth", "focal_baseline", "a positive focal x baseline [px m]", focal_baseline
        )
    depth = frame_array(depth, "depth", "disparity_from_depth")
    out = np.zeros_like(depth)
    valid = np.isfinite(depth) & (depth > 0)
    out[valid] = float(focal_baseline) / depth[valid]
    return out


def disparity_pair(
    pred_depth: object, gt_depth: object, focal_baseline: float
) -> tuple[np.ndarray, np.ndarray]:
    """The (N,) predicted and GT disparities of a depth frame's valid GT pixels (DSEC, docs/design.md §8).

    GT disparity = ``focal_baseline / gt_depth`` [px] over the pixels with finite ``gt_depth > 0``; the
    predicted disparity is ``1 / pred_depth`` (its scale is set by the scale mode).

    Raises:
        EvdepthInputError: a predicted depth that is not positive on a valid pixel.
    """
    source = "disparity_pair"
    gt = disparity_from_depth(gt_depth, focal_baseline)
    pred = frame_array(pred_depth, "pred_depth", source)
    if pred.shape != gt.shape:
        raise input_error(source, "pred_depth", f"shape {gt.shape} like gt_depth", pred.shape)
    valid = gt > 0
    if np.any(valid & ~(pred > 0)) or not np.all(np.isfinite(pred[valid])):
        raise input_error(source, "pred_depth", "positive finite depth on valid pixels", "depth <= 0 or NaN")
    return 1.0 / pred[valid], gt[valid]


def _error_curves(pred: np.ndarray, gt: np.ndarray, grid: np.ndarray) -> dict[str, np.ndarray]:
    """``disparity_errors`` of one frame at every scale of ``grid`` at once, without an (N, G) matrix.

    With ``r = gt / pred`` (pred > 0): ``sum |s pred - gt| = sum pred |s - r|``, a weighted L1 distance
    evaluated for all s from the sorted r and cumulative sums; ``sum (s pred - gt)^2`` is a quadratic in s;
    ``|s pred - gt| > t`` iff ``s > (gt + t) / pred`` or ``s < (gt - t) / pred``, counted by binary search.
    Exact up to float rounding (an error exactly at a threshold may fall on either side).
    """
    n = pred.size
    ratio = gt / pred
    order = np.argsort(ratio)
    r, w, g = ratio[order], pred[order], gt[order]
    cum_w = np.concatenate([[0.0], np.cumsum(w)])
    cum_g = np.concatenate([[0.0], np.cumsum(g)])
    k = np.searchsorted(r, grid, side="left")  # r[:k] < s
    below = grid * cum_w[k] - cum_g[k]
    above = (cum_g[-1] - cum_g[k]) - grid * (cum_w[-1] - cum_w[k])
    square = grid**2 * np.dot(pred, pred) - 2.0 * grid * np.dot(pred, gt) + np.dot(gt, gt)
    curves = {"mae": (below + above) / n, "rmse": np.sqrt(np.maximum(square, 0.0) / n)}
    for t in PE_THRESHOLDS:
        over = np.sort((gt + t) / pred)
        under = np.sort((gt - t) / pred)
        count = np.searchsorted(over, grid, side="left") + n - np.searchsorted(under, grid, side="right")
        curves[_pe_key(t)] = 100.0 * count / n
    return curves


@dataclass(frozen=True)
class BestScale:
    """The outcome of :class:`BestScaleSearch`: the one factor and the dataset figures it gives.

    ``errors``: ``mae``, ``rmse`` [px], ``1pe``, ``2pe`` [%], means over ``frames`` of the per-frame values
    at ``scale``; ``at_grid_edge``: the least MAE lies at an end of ``grid`` (widen it).
    """

    scale: float
    errors: dict[str, float]
    frames: int
    at_grid_edge: bool
    grid: ScaleGrid


class BestScaleSearch:
    """The paper's *best* scale: ONE factor for the whole evaluation set, grid-searched for the least MAE.

    ``add(pred, gt)`` takes the (N,) valid disparities of one frame (:func:`disparity_pair`) and adds its
    errors at every grid scale (:func:`_error_curves`); nothing per frame is kept, so memory is bounded by
    the grid. :meth:`result` picks the grid scale of least mean-over-frames MAE (first on ties) and reports
    every figure at that scale.
    """

    def __init__(self, grid: ScaleGrid) -> None:
        self.grid = grid
        self._scales = grid.values()
        self._sums: dict[str, np.ndarray] = {}
        self.frames = 0

    def add(self, pred: np.ndarray, gt: np.ndarray) -> None:
        pred = np.asarray(pred, np.float64)
        gt = np.asarray(gt, np.float64)
        if pred.shape != gt.shape or pred.ndim != 1:
            raise input_error(
                "BestScaleSearch.add", "pred/gt", "two (N,) arrays", f"{pred.shape}, {gt.shape}"
            )
        if pred.size == 0:
            return
        if not (np.all(np.isfinite(pred)) and np.all(pred > 0)):
            raise input_error("BestScaleSearch.add", "pred", "positive finite disparities", "<= 0 or NaN")
        for key, curve in _error_curves(pred, gt, self._scales).items():
            self._sums[key] = self._sums.get(key, 0.0) + curve
        self.frames += 1

    def result(self) -> BestScale | None:
        """The best scale and its figures; None before any frame."""
        if not self.frames:
            return None
        i = int(np.argmin(self._sums["mae"]))
        errors = {key: float(total[i] / self.frames) for key, total in self._sums.items()}
        at_edge = i in (0, self._scales.size - 1)
        return BestScale(float(self._scales[i]), errors, self.frames, at_edge, self.grid)


class DisparityAccumulator:
    """Dataset disparity figures (DSEC, Table 2) of depth frames in the scale modes ``scales``.

    - ``"median"``: per-frame median scale, metrics averaged over frames (keys ``disp_median_*``, with the
      mean ``disp_median_scale``);
    - ``"approx"``: the fixed ``ratio`` (estimated on the training split, see ``disp_ratio_estimate``);
    - ``"best"``: one factor for all frames (:class:`BestScaleSearch` over ``grid``).

    ``disp_ratio_estimate`` = the median over frames of the per-frame median scales: run on the training
    split, it is the ratio of the ``"approx"`` mode. ``constant=True`` scores a constant depth instead (the
    baseline; no ``approx``, no scale keys).
    """

    def __init__(
        self,
        scales: Sequence[str],
        grid: ScaleGrid | None = None,
        ratio: float | None = None,
        constant: bool = False,
    ) -> None:
        source = "DisparityAccumulator"
        bad = [s for s in scales if s not in DISPARITY_SCALES]
        if bad or not scales:
            raise input_error(
                source, "disparity.scales", f"a non-empty list among {list(DISPARITY_SCALES)}", list(scales)
            )
        if "approx" in scales and not constant:
            check_positive(source, "disparity.approx_ratio", ratio)
        if "best" in scales and not isinstance(grid, ScaleGrid):
            raise input_error(source, "disparity.best_grid", "a ScaleGrid for the 'best' mode", repr(grid))
        self.scales = tuple(s for s in scales if not (constant and s == "approx"))
        self.ratio = ratio
        self.constant = constant
        self._per_frame = MetricAccumulator()
        self._median_scales: list[float] = []
        self._best = BestScaleSearch(grid) if "best" in self.scales else None
        self.frames = 0  # frames with at least one valid GT pixel

    def add(self, pred_depth: object, gt_depth: object, focal_baseline: float) -> None:
        """Score one frame: (H, W) predicted depth (any scale) against GT depth [m] (0 = invalid)."""
        pred, gt = disparity_pair(pred_depth, gt_depth, focal_baseline)
        if gt.size == 0:
            return
        if self.constant:
            pred = np.ones_like(gt)
        scores: dict[str, float] = {}
        for mode in self.scales:
            if mode == "best":
                continue
            m = disparity_metrics(pred[None], gt[None], scale=mode, ratio=self.ratio)
            scores.update(
                {f"disp_{mode}_{k}": v for k, v in m.items() if not (self.constant and k == "scale")}
            )
        if scores:
            self._per_frame.add(scores)
        self.frames += 1
        if not self.constant:
            self._median_scales.append(median_scale(pred, gt, np.ones(gt.shape, bool)))
        if self._best is not None:
            self._best.add(pred, gt)

    def best(self) -> BestScale | None:
        """The ``"best"`` mode's outcome (None without the mode or frames)."""
        return None if self._best is None else self._best.result()

    def mean(self) -> dict[str, float]:
        """``disp_{mode}_{mae,rmse,1pe,2pe[,scale]}`` and ``disp_ratio_estimate``; ``{}`` without frames."""
        out = self._per_frame.mean()
        best = self.best()
        if best is not None:
            out.update({f"disp_best_{k}": v for k, v in best.errors.items()})
            if not self.constant:
                out["disp_best_scale"] = best.scale
        if self._median_scales:
            out["disp_ratio_estimate"] = float(np.median(self._median_scales))
        return out
