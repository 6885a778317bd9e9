"""The loss of one loss window: ``L_CM + λ·L_geo (+ μ·L_guard)``, and its RSAT (docs/design.md §4, §5).

For a window of T bins the network gave, per bin k, a depth map ``depths[:, k]`` (at edge k + 1) and a
pose ``poses[:, k]`` (edge k + 1 -> edge k). They become T flow maps (``flow_from_depth_pose``), the
window's events are warped through them to the T + 1 bin edges and splatted by the CM backend
(``warp_splat``), and the sharpness of the images of warped events is the CM loss. The geometric
consistency term (Bian et al. 2019) ties consecutive depth maps of the window together. Training
(:func:`window_loss`) and held-out evaluation (:func:`window_flows`, :func:`window_cm`, :func:`window_rsat`)
compose the same functions.

The warp-out guard (docs/design.md §4.1): DESIGN §4's loss masks every event that leaves the image, so
the state where *every* event leaves scores 0, the loss's global minimum, with no gradient back out of it.
A high learning rate reaches it within a few steps (depth -> 0, flows of tens of pixels per bin). The guard
is a penalty on motion beyond physical bounds (:func:`motion_bound_penalty`, weight μ = ``guard_weight``; 0
gives the paper's loss), which, together with the network's depth floor (``DepthPoseNet(min_depth=...)``:
without it the Softplus saturates at depth 0, where no gradient reaches the depth head), keeps training out
of that state (measured: docs/design.md §4.1).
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
from evdepth.phase_timer import NO_TIMER, PhaseTimer


@dataclass
class WindowLoss:
    """The loss terms of B loss windows.

    Attributes:
        total: scalar ``cm + geo_weight * geo + guard_weight * guard`` (differentiable w.r.t. depths, poses).
        cm: scalar CM loss (mean over windows and references of docs/design.md §4's ``L[b, r]``).
        geo: scalar geometric consistency loss (0 when ``geo_weight`` is 0 or T < 2).
        guard: scalar warp-out guard penalty (:func:`motion_bound_penalty`; 0 when ``guard_weight`` is 0).
        flows: (B, T, 2, H, W) flow maps [px/bin] the events were warped through.
        iwe, iwt: (B, 2, T+1, H, W) images of warped events / timestamps.
    """

    total: Tensor
    cm: Tensor
    geo: Tensor
    guard: Tensor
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
    base: int,
    geo_weight: float,
    geo_direction: str,
    guard_weight: float = 0.0,
    guard_rotation: float | None = None,
    guard_translation: float | None = None,
    own_cm_loss: bool = True,
    timer: PhaseTimer = NO_TIMER,
) -> WindowLoss:
    """``L_CM + geo_weight · L_geo + guard_weight · L_guard`` over B windows of T bins.

    The settings are the ``loss`` config group's (``conf/loss/default.yaml``, its one home).

    Args:
        depths: (B, T, 1, H, W) predicted depth per bin (at its end edge), > 0.
        poses: (B, T, 6) predicted relative pose per bin (ω [rad], t), edge k + 1 -> edge k.
        K: (B, 3, 3) intrinsics [px].
        events: the window's events (``events.B == B``, ``events.T == T``, bin index relative to the window).
        backend: CM warp-and-splat backend.
        base: half-width in bins of the references an event contributes to (docs/design.md §3.5).
        geo_weight: λ, the weight of the geometric consistency term (0 disables it).
        guard_weight: μ, the weight of the warp-out guard (0: off, the paper's loss, docs/design.md §4).
        guard_rotation, guard_translation: the guard's bounds, see :func:`motion_bound_penalty` (needed when
            ``guard_weight`` is not 0).
        geo_direction: which depth map of a pair L_geo projects into the other's view
            (:data:`~evdepth.geometry.consistency.GEO_DIRECTIONS`).
        own_cm_loss: the backend's own CM loss where it has one (``CMBackend.own_cm_loss``, the default);
            False: the shared loss of :mod:`evdepth.loss.cm` (the reference of ``jobs/check_loss_curve.py``).
        timer: times the phases ``flow`` (flow maps), ``cm_loss`` (warp, splat and CM loss), ``geo_loss`` and
            ``guard`` (each only where it is computed; :mod:`evdepth.phase_timer`).
    """
    if (events.B, events.T) != tuple(depths.shape[:2]):
        raise input_error(
            "window_loss",
            "events",
            f"B={depths.shape[0]}, T={depths.shape[1]} like depths",
            f"B={events.B}, T={events.T}",
        )
    with timer.measure("flow"):
        flows = window_flows(depths, poses, K)
    with timer.measure("cm_loss"):
        iwe, iwt = warp_window(flows, events, backend, base)
        cm = cm_loss(iwe, iwt, backend=backend if own_cm_loss else None)
    if geo_weight and depths.shape[1] >= 2:
        with timer.measure("geo_loss"):
            Kd = K.to(depths.dtype)
            geo = window_geometric_consistency(depths, poses, Kd, direction=geo_direction).loss
    else:
        geo = depths.new_zeros(())
    if guard_weight:
        if guard_rotation is None or guard_translation is None:
            raise input_error(
                "window_loss",
                "guard_rotation, guard_translation",
                "the guard's bounds with guard_weight",
                None,
            )
        with timer.measure("guard"):
            guard = motion_bound_penalty(depths, poses, guard_rotation, guard_translation)
    else:
        guard = depths.new_zeros(())
    total = cm + geo_weight * geo + guard_weight * guard
    return WindowLoss(total=total, cm=cm, geo=geo, guard=guard, flows=flows, iwe=iwe, iwt=iwt)


def motion_bound_penalty(
    depths: Tensor,
    poses: Tensor,
    max_rotation: float,
    max_translation: float,
) -> Tensor:
    """The warp-out guard's penalty on motion beyond physical bounds per bin (docs/design.md §4.1).

    ``relu(|ω| / max_rotation - 1)²`` per bin plus ``relu(|t| / D / max_translation - 1)²`` per pixel, each
    averaged: 0 while every bin rotates less than ``max_rotation`` and translates less than
    ``max_translation`` of each pixel's depth, growing with the motion of a collapse. Both terms act on the
    network's outputs directly, so their gradient also exists where the flow's does not (points turned
    behind the camera, all events warped out).

    Args:
        depths: (B, T, 1, H, W) predicted depth per bin (scene units, > 0).
        poses: (B, T, 6) predicted relative pose per bin (ω [rad], t [scene units]).
        max_rotation: rotation bound [rad per bin] (``loss.guard.max_rotation``).
        max_translation: translation bound [share of the depth per bin] (``loss.guard.max_translation``).
    """
    rotation = torch.linalg.vector_norm(poses[..., :3], dim=-1) / max_rotation
    translation = torch.linalg.vector_norm(poses[..., 3:], dim=-1)[..., None, None, None] / depths
    return (rotation - 1).relu().square().mean() + (translation / max_translation - 1).relu().square().mean()


def warp_window(flows: Tensor, events: EventBatch, backend: CMBackend, base: int) -> tuple[Tensor, Tensor]:
    """IWE and IWT (B, 2, T+1, H, W) of the window's events warped through ``flows`` (B, T, 2, H, W)."""
    return backend.warp_splat(*events.cm_args(flows.dtype), flows, base)


def window_cm(flows: Tensor, events: EventBatch, backend: CMBackend, base: int) -> Tensor:
    """The scalar CM loss of the window's events under ``flows`` (B, T, 2, H, W) [px/bin]."""
    return cm_loss(*warp_window(flows, events, backend, base), backend=backend)


@torch.no_grad()
def kept_fraction(iwe: Tensor, events: EventBatch, base: int) -> Tensor:
    """Per window (B,), the share of the events' contributions that stayed inside the image.

    An event of bin i contributes one unit of splat weight to each reference r with
    ``i - base + 1 <= r <= i + base`` (0 <= r <= T) unless it is masked (docs/design.md §3.4); the share is
    the IWE's total mass over the mass of all contributions. 1: no event left the image; 0: the warp-out
    collapse (docs/design.md §4.1).
    """
    T = events.T
    refs = (events.bin + base).clamp(max=T) - (events.bin - base + 1).clamp(min=0) + 1
    expected = torch.zeros(events.B, dtype=iwe.dtype, device=iwe.device)
    expected.index_add_(0, events.batch, refs.to(iwe.dtype))
    return iwe.sum(dim=(1, 2, 3, 4)) / expected.clamp(min=1)


@torch.no_grad()
def window_rsat(flows: Tensor, events: EventBatch, backend: CMBackend) -> Tensor:
    """RSAT per window (B,) of the window's events under ``flows`` (B, T, 2, H, W) (docs/design.md §4)."""
    return rsat(*events.cm_args(flows.dtype), flows, backend)
