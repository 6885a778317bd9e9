"""Losses on images of warped events (docs/design.md §4) and the loss of a window of bins (§4, §5)."""

from evdepth.loss.cm import cm_loss, cm_loss_per_reference, rsat
from evdepth.loss.window import (
    WindowLoss,
    kept_fraction,
    motion_bound_penalty,
    warp_window,
    window_cm,
    window_flows,
    window_loss,
    window_rsat,
)

__all__ = [
    "WindowLoss",
    "motion_bound_penalty",
    "kept_fraction",
    "cm_loss",
    "cm_loss_per_reference",
    "rsat",
    "warp_window",
    "window_cm",
    "window_flows",
    "window_loss",
    "window_rsat",
]
