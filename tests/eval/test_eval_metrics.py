"""Depth metrics against values worked out by hand on tiny arrays (disparity: test_scale_modes.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from evdepth.errors import EvdepthInputError
from evdepth.eval.depth_metrics import (
    MetricAccumulator,
    constant_depth_baseline,
    depth_metric_keys,
    depth_metrics,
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
