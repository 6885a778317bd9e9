"""A supervised depth loss, for the ceiling diagnostic: what the network reaches with GT depth.

The scale-invariant log error of Eigen et al. (2014): with ``d = log D_pred − log D_gt`` over the pixels with
valid GT (``D_gt > 0``), ``L = mean(d²) − λ · mean(d)²``. With λ = 1 it is the variance of the log error,
blind to a global scale like the median-scaled evaluation (docs/design.md §8), so the ceiling is
comparable with the self-supervised network, which only knows depth up to scale.
"""

from __future__ import annotations

import torch
from torch import Tensor

from evdepth.errors import input_error

#: λ of the scale-invariant loss: 1 ignores a global scale entirely.
DEFAULT_SCALE_INVARIANCE = 1.0


def scale_invariant_depth_loss(
    depths: Tensor, gt_depths: Tensor, scale_invariance: float = DEFAULT_SCALE_INVARIANCE
) -> Tensor:
    """Scalar ``mean(d²) − λ·mean(d)²`` per window, averaged over the windows (B).

    Args:
        depths: (B, T, 1, H, W) predicted depth per bin, > 0.
        gt_depths: (B, T, H, W) GT depth at the same bin edges [m], 0 = invalid.
        scale_invariance: λ in [0, 1].

    Windows without a valid GT pixel contribute 0.
    """
    if depths.shape[:2] + depths.shape[3:] != gt_depths.shape or depths.shape[2] != 1:
        raise input_error(
            "scale_invariant_depth_loss",
            "gt_depths",
            f"shape {tuple(depths.shape[:2] + depths.shape[3:])} like depths without its channel",
            tuple(gt_depths.shape),
        )
    valid = gt_depths > 0
    d = torch.where(
        valid, depths[:, :, 0].log() - gt_depths.clamp(min=1e-6).log(), torch.zeros_like(gt_depths)
    )
    n = valid.flatten(1).sum(1).clamp(min=1)
    mean = d.flatten(1).sum(1) / n
    mean_square = d.square().flatten(1).sum(1) / n
    return (mean_square - scale_invariance * mean.square()).mean()
