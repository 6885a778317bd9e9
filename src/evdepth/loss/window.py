"""The loss of one loss window: ``L_CM + λ·L_geo``, and its RSAT (docs/design.md §4, §5).

For a window of T bins the network gave, per bin k, a depth map ``depths[:, k]`` (at edge k + 1) and a
pose ``poses[:, k]`` (edge k + 1 -> edge k). They become T flow maps (``flow_from_depth_pose``), the
window's events are warped through them to the T + 1 bin edges and splatted by the CM backend
(``warp_splat``), and the sharpness of the images of warped events is the CM loss. The geometric
consistency term (Bian et al. 2019) ties consecutive depth maps of the window together. Training
(:func:`window_loss`) and held-out evaluation (:func:`window_flows`, :func:`window_cm`, :func:`window_rsat`)
compose the same functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from evdepth.backends import CMBackend
from evdepth.errors import input_error
from evdepth.events.batch import EventBatch
from evdepth.geometry import flow_from_depth_pose, window_geometric_consistency
from evdepth.loss.cm import cm_loss, rsat

#: λ of docs/design.md §4: the weight of the geometric consistency term.
DEFAULT_GEO_WEIGHT = 0.05


@dataclass
class WindowLoss:
    """The loss terms of B loss windows.

    Attributes:
        total: scalar ``cm + geo_weight * geo`` (differentiable w.r.t. depths and poses).
        cm: scalar CM loss (mean over windows and references of docs/design.md §4's ``L[b, r]``).
        geo: scalar geometric consistency loss (0 when ``geo_weight`` is 0 or T < 2).
        flows: (B, T, 2, H, W) flow maps [px/bin] the events were warped through.
        iwe, iwt: (B, 2, T+1, H, W) images of warped events / timestamps.
    """

    total: Tensor
    cm: Tensor
    geo: Tensor
    flows: Tensor
    iwe: Tensor
    iwt: Tensor


def window_flows(depths: Tensor, poses: Tensor, K: Tensor) -> Tensor:
    """Flow maps (B, T, 2, H, W) [px/bin] from depths (B, T, 1, H, W), poses (B, T, 6) and K (B, 3, 3)."""
    if depths.ndim != 5 or depths.shape[2] != 1:
        raise input_error("window_loss", "depths", "shape (B, T, 1, H, W)", tuple(depths.shape))
    if tuple(poses.shape) != (*depths.shape[:2], 6):
        raise input_error("window_loss", "poses", f"shape {(*depths.shape[:2], 6)}", tuple(poses.shape))
    if K.ndim != 3 or tuple(K.shape) != (depths.shape[0], 3, 3):
        raise input_error("window_loss", "K", f"shape {(depths.shape[0], 3, 3)}", tuple(K.shape))
    Kt = K.to(depths.dtype)[:, None].expand(-1, depths.shape[1], -1, -1)
    return flow_from_depth_pose(depths, poses, Kt)


def window_loss(
    depths: Tensor,
    poses: Tensor,
    K: Tensor,
    events: EventBatch,
    backend: CMBackend,
    *,
    base: int = 5,
    geo_weight: float = DEFAULT_GEO_WEIGHT,
) -> WindowLoss:
    """``L_CM + geo_weight · L_geo`` over B windows of T bins.

    Args:
        depths: (B, T, 1, H, W) predicted depth per bin (at its end edge), > 0.
        poses: (B, T, 6) predicted relative pose per bin (ω [rad], t), edge k + 1 -> edge k.
        K: (B, 3, 3) intrinsics [px].
        events: the window's events (``events.B == B``, ``events.T == T``, bin index relative to the window).
        backend: CM warp-and-splat backend.
        base: half-width in bins of the references an event contributes to (docs/design.md §3.5).
        geo_weight: λ, the weight of the geometric consistency term (0 disables it).
    """
    if (events.B, events.T) != tuple(depths.shape[:2]):
        raise input_error(
            "window_loss",
            "events",
            f"B={depths.shape[0]}, T={depths.shape[1]} like depths",
            f"B={events.B}, T={events.T}",
        )
    flows = window_flows(depths, poses, K)
    iwe, iwt = warp_window(flows, events, backend, base)
    cm = cm_loss(iwe, iwt)
    if geo_weight and depths.shape[1] >= 2:
        geo = window_geometric_consistency(depths, poses, K.to(depths.dtype)).loss
    else:
        geo = depths.new_zeros(())
    return WindowLoss(total=cm + geo_weight * geo, cm=cm, geo=geo, flows=flows, iwe=iwe, iwt=iwt)


def warp_window(flows: Tensor, events: EventBatch, backend: CMBackend, base: int) -> tuple[Tensor, Tensor]:
    """IWE and IWT (B, 2, T+1, H, W) of the window's events warped through ``flows`` (B, T, 2, H, W)."""
    return backend.warp_splat(*events.cm_args(flows.dtype), flows, base)


def window_cm(flows: Tensor, events: EventBatch, backend: CMBackend, base: int) -> Tensor:
    """The scalar CM loss of the window's events under ``flows`` (B, T, 2, H, W) [px/bin]."""
    return cm_loss(*warp_window(flows, events, backend, base))


@torch.no_grad()
def window_rsat(flows: Tensor, events: EventBatch, backend: CMBackend) -> Tensor:
    """RSAT per window (B,) of the window's events under ``flows`` (B, T, 2, H, W) (docs/design.md §4)."""
    return rsat(*events.cm_args(flows.dtype), flows, backend)
