"""Losses on images of warped events (docs/design.md §4) and the loss of a window of bins (§4, §5)."""

from evdepth.loss.cm import cm_loss, cm_loss_per_reference, rsat
from evdepth.loss.window import (
    DEFAULT_GEO_WEIGHT,
    WindowLoss,
    warp_window,
    window_cm,
    window_flows,
    window_loss,
    window_rsat,
)

__all__ = [
    "DEFAULT_GEO_WEIGHT",
    "WindowLoss",
    "cm_loss",
    "cm_loss_per_reference",
    "rsat",
    "warp_window",
    "window_cm",
    "window_flows",
    "window_loss",
    "window_rsat",
]
