"""Depth and disparity metrics against values worked out by hand on tiny arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from evdepth.errors import EvdepthInputError
from evdepth.eval.metrics import (
    MetricAccumulator,
    constant_depth_baseline,
    depth_disparity_metrics,
    depth_metric_keys,
    depth_metrics,
    disparity_metrics,
    grid_search_scale,
    median_scale,
)

# Hand case. valid = gt > 0: gt 2, 4, 12, 25, 40 (median 12) with pred 1, 2, 5, 10, 20 (median 5): s = 2.4.
# Scaled prediction 2.4, 4.8, 12, 24, 48 -> absolute errors 0.4, 0.8, 0, 1, 8. The pixel with gt 0 has a
# prediction of 5 and an event: it must never count.
GT = np.array([[2.0, 4.0, 0.0], [12.0, 25.0, 40.0]])
PRED = np.array([[1.0, 2.0, 5.0], [5.0, 10.0, 20.0]])
EVENTS = np.array([[1, 0, 1], [0, 3, 1]])  # events & valid: gt 2, 25, 40


def test_median_scale_uses_only_valid_pixels():
    assert median_scale(PRED, GT, GT > 0) == pytest.approx(2.4)
    # Without the mask, the invalid pixel would move both medians.
    assert median_scale(PRED, GT, np.ones_like(GT, bool)) != pytest.approx(2.4)


def test_depth_metrics_by_hand():
    m = depth_metrics(PRED, GT, EVENTS)
    expected = {
        "mae_10_dense": (0.4 + 0.8) / 2,
        "mae_20_dense": (0.4 + 0.8 + 0.0) / 3,
        "mae_30_dense": (0.4 + 0.8 + 0.0 + 1.0) / 4,
        "abs_rel": (0.4 / 2 + 0.8 / 4 + 0 + 1 / 25 + 8 / 40) / 5,
        "rmse": math.sqrt((0.16 + 0.64 + 0 + 1 + 64) / 5),
        "mae_10_events": 0.4,
        "mae_20_events": 0.4,
        "mae_30_events": (0.4 + 1.0) / 2,
        "abs_rel_events": (0.4 / 2 + 1 / 25 + 8 / 40) / 3,
        "rmse_events": math.sqrt((0.16 + 1 + 64) / 3),
        "scale": 2.4,
    }
    assert set(m) == set(expected) == set(depth_metric_keys())
    for k, v in expected.items():
        assert m[k] == pytest.approx(v, rel=1e-12), k


def test_depth_metrics_invariant_to_prediction_scale_and_invalid_pixels():
    ref = depth_metrics(PRED, GT, EVENTS)
    pred = PRED * 7.3
    pred[0, 2] = np.nan  # a non-finite prediction where there is no GT is ignored
    m = depth_metrics(torch.from_numpy(pred), torch.from_numpy(GT), EVENTS)
    for k in ref:
        expected = ref[k] / 7.3 if k == "scale" else ref[k]
        assert m[k] == pytest.approx(expected, rel=1e-12), k


def test_event_mask_from_count_frame_and_missing_sets():
    frame = np.stack([EVENTS, np.zeros_like(EVENTS)]).astype(np.float32)  # (2, H, W): negative events only
    assert depth_metrics(PRED, GT, frame) == depth_metrics(PRED, GT, EVENTS > 0)
    # No events on valid pixels: no *_events key at all (not NaN, not 0).
    only_invalid = np.zeros_like(EVENTS)
    only_invalid[0, 2] = 5
    m = depth_metrics(PRED, GT, only_invalid)
    assert not any(k.endswith("_events") for k in m)
    assert m["mae_10_dense"] == pytest.approx(0.6)
    # A cutoff below every GT depth gives no key for it; max_depth drops far pixels everywhere.
    assert "mae_1_dense" not in depth_metrics(PRED, GT, cutoffs=(1.0,))
    near = depth_metrics(PRED, GT, max_depth=20.0)  # valid 2, 4, 12: median 4 / median pred 2 = 2
    assert near["scale"] == pytest.approx(2.0)
    assert near["rmse"] == pytest.approx(math.sqrt((0 + 0 + 2.0**2) / 3))
    assert depth_metrics(PRED, np.zeros_like(GT)) == {}


def test_constant_depth_baseline_is_median_prediction():
    # Every constant becomes median(gt) = 12: errors 10, 8, 0, 13, 28.
    b = constant_depth_baseline(GT, EVENTS)
    assert "scale" not in b
    assert b["mae_10_dense"] == pytest.approx(9.0)
    assert b["mae_30_dense"] == pytest.approx((10 + 8 + 0 + 13) / 4)
    assert b["abs_rel"] == pytest.approx((10 / 2 + 8 / 4 + 0 + 13 / 25 + 28 / 40) / 5)
    assert b["mae_30_events"] == pytest.approx((10 + 13) / 2)
    other = depth_metrics(np.full_like(GT, 0.37), GT, EVENTS)
    other.pop("scale")
    assert other == pytest.approx(b)


def test_depth_metric_errors():
    with pytest.raises(EvdepthInputError, match="pred"):
        depth_metrics(PRED[:, :2], GT)
    with pytest.raises(EvdepthInputError, match="event_mask"):
        depth_metrics(PRED, GT, EVENTS[:, :2])
    bad = PRED.copy()
    bad[1, 1] = np.inf
    with pytest.raises(EvdepthInputError, match="finite"):
        depth_metrics(bad, GT)
    with pytest.raises(EvdepthInputError, match="positive median"):
        median_scale(-PRED, GT, GT > 0)
    with pytest.raises(EvdepthInputError, match="valid"):
        median_scale(PRED, GT, np.zeros_like(GT, bool))


# Disparity hand case: after scale 2, errors 0.5, 1.5, 3, 0 on the four valid pixels (gt 0 = invalid).
D_GT = np.array([[10.0, 20.0, 30.0], [40.0, 0.0, 0.0]])
D_PRED = np.array([[10.5, 21.5, 27.0], [40.0, 99.0, 1.0]]) / 2.0


def test_disparity_metrics_approx_scale_by_hand():
    m = disparity_metrics(D_PRED, D_GT, scale="approx", ratio=2.0)
    assert m["scale"] == 2.0
    assert m["mae"] == pytest.approx((0.5 + 1.5 + 3 + 0) / 4)
    assert m["rmse"] == pytest.approx(math.sqrt((0.25 + 2.25 + 9 + 0) / 4))
    assert m["1pe"] == pytest.approx(50.0)  # 1.5 and 3 exceed 1 px
    assert m["2pe"] == pytest.approx(25.0)  # only 3 exceeds 2 px
    # An explicit mask excluding the largest error.
    valid = D_GT > 0
    valid[0, 2] = False
    m = disparity_metrics(D_PRED, D_GT, valid, scale="approx", ratio=2.0)
    assert m["mae"] == pytest.approx(2.0 / 3)
    assert m["2pe"] == 0.0


def test_disparity_median_scale():
    # median gt 25, median pred (10.75 + 13.5) / 2 = 12.125.
    m = disparity_metrics(D_PRED, D_GT, scale="median")
    s = 25.0 / 12.125
    err = np.abs(s * np.array([5.25, 10.75, 13.5, 20.0]) - np.array([10, 20, 30, 40]))
    assert m["scale"] == pytest.approx(s)
    assert m["mae"] == pytest.approx(err.mean())
    assert m["1pe"] == pytest.approx(100 * np.mean(err > 1))


def test_best_scale_grid_search_finds_known_scale():
    # Ratios gt/pred: 2.5, 2.5, 0.6, 0.8, 2.5 with weights pred 0.4, 0.8, 5, 5, 2: the MAE-minimising scale is
    # the weighted median of the ratios = 0.8 (cumulative weights 5, 10 of 13.2), while the median scale is
    # median(gt) / median(pred) = 3 / 2 = 1.5.
    gt = np.array([[1.0, 2.0, 3.0, 4.0, 5.0]])
    pred = np.array([[0.4, 0.8, 5.0, 5.0, 2.0]])
    grid = np.round(np.arange(0.1, 3.0, 0.01), 2)
    assert grid_search_scale(pred, gt, gt > 0, grid) == pytest.approx(0.8)
    best = disparity_metrics(pred, gt, scale="best", grid=grid)
    assert best["scale"] == pytest.approx(0.8)
    assert best["mae"] == pytest.approx((0.68 + 1.36 + 1 + 0 + 3.4) / 5)
    median = disparity_metrics(pred, gt, scale="median")
    assert median["scale"] == pytest.approx(1.5)
    assert best["mae"] < median["mae"]
    # The default grid (relative to the median scale) gets within its step of the optimum.
    assert disparity_metrics(pred, gt, scale="best")["scale"] == pytest.approx(0.8, rel=4e-3)


def test_depth_prediction_scored_as_disparity():
    # fb = 8 px m: GT depth 2, 4 -> disparity 4, 2 (depth 0 invalid). Predicted depth 1, 2 (any scale) ->
    # inverse 1, 0.5; median scale = median(4, 2) / median(1, 0.5) = 3 / 0.75 = 4 -> disparity 4, 2: exact.
    gt = np.array([[2.0, 4.0, 0.0]])
    m = depth_disparity_metrics(np.array([[1.0, 2.0, 7.0]]), gt, 8.0, scales=("median", "approx"), ratio=2.0)
    assert m["disp_median_scale"] == pytest.approx(4.0) and m["disp_median_mae"] == pytest.approx(0.0)
    # approx ratio 2: disparity 2, 1 -> errors 2, 1.
    assert m["disp_approx_mae"] == pytest.approx(1.5) and m["disp_approx_1pe"] == pytest.approx(50.0)
    # The constant baseline predicts median disparity 3 everywhere: errors 1, 1; no approx, no scale keys.
    b = depth_disparity_metrics(
        np.array([[1.0, 2.0, 7.0]]), gt, 8.0, scales=("median", "approx"), ratio=2.0, constant=True
    )
    assert b == {
        "disp_median_mae": 1.0,
        "disp_median_rmse": 1.0,
        "disp_median_1pe": 0.0,
        "disp_median_2pe": 0.0,
    }
    with pytest.raises(EvdepthInputError, match="positive depth"):
        depth_disparity_metrics(np.array([[0.0, 2.0, 7.0]]), gt, 8.0)


def test_disparity_errors_and_empty():
    with pytest.raises(EvdepthInputError, match="ratio"):
        disparity_metrics(D_PRED, D_GT, scale="approx")
    with pytest.raises(EvdepthInputError, match="scale"):
        disparity_metrics(D_PRED, D_GT, scale="mean")
    with pytest.raises(EvdepthInputError, match="grid"):
        grid_search_scale(D_PRED, D_GT, D_GT > 0, [])
    assert disparity_metrics(D_PRED, np.zeros_like(D_GT)) == {}


def test_accumulator_skips_frames_without_gt():
    acc = MetricAccumulator()
    acc.add({"a": 1.0, "b": 2.0})
    acc.add({})  # no valid GT
    acc.add(depth_metrics(PRED, np.zeros_like(GT)))  # no valid GT either
    acc.add({"a": 3.0})
    acc.add(None)
    assert acc.mean() == {"a": 2.0, "b": 2.0}
    assert acc.counts() == {"a": 2, "b": 1}
    assert (acc.frames, acc.skipped) == (2, 3)
    with pytest.raises(EvdepthInputError, match="finite"):
        acc.add({"a": float("nan")})
