"""The scale-invariant depth loss of the supervised ceiling diagnostic, against hand computations."""

from __future__ import annotations

import math

import pytest
import torch

from evdepth.errors import EvdepthInputError
from evdepth.loss.supervised import scale_invariant_depth_loss


def test_a_global_scale_costs_nothing_and_log_errors_are_their_variance():
    gt = torch.rand(2, 3, 4, 5, dtype=torch.float64) * 10 + 1
    assert scale_invariant_depth_loss(3.7 * gt[:, :, None], gt).item() == pytest.approx(0.0, abs=1e-12)
    factors = torch.tensor([1.0, math.e, 1.0, math.e], dtype=torch.float64)  # log errors 0, 1, 0, 1
    pred = gt[:1, :1, :1, :4] * factors  # one window, one bin, a 1 x 4 image
    loss = scale_invariant_depth_loss(pred[:, :, None], gt[:1, :1, :1, :4])
    assert loss.item() == pytest.approx(0.25)  # mean(d²) - mean(d)² = 0.5 - 0.25
    half = scale_invariant_depth_loss(pred[:, :, None], gt[:1, :1, :1, :4], scale_invariance=0.5)
    assert half.item() == pytest.approx(0.5 - 0.5 * 0.25)


def test_invalid_gt_pixels_are_ignored_and_shapes_checked():
    gt = torch.full((1, 1, 2, 2), 2.0)
    gt[0, 0, 0, 0] = 0.0  # invalid
    pred = torch.full((1, 1, 1, 2, 2), 2.0)
    pred[0, 0, 0, 0, 0] = 50.0  # wrong, but where GT is invalid
    assert scale_invariant_depth_loss(pred, gt).item() == pytest.approx(0.0, abs=1e-7)
    with pytest.raises(EvdepthInputError, match="gt_depths"):
        scale_invariant_depth_loss(pred, gt[:, :, :1])
