"""One learning step of the recurrent depth/pose network, for every caller that learns (design §6, §7).

A step on a loss window of T bins: the T recurrent forwards (:func:`forward_window`), the window's loss
for the schedule's variant (:func:`learning_loss`: ``L_CM + λ·L_geo + μ·L_guard`` of
:func:`~evdepth.loss.window.window_loss`), backward, gradient-norm clip, the optimiser's step, then the
recurrent state is detached (truncated BPTT, :func:`optimizer_step`). The offline and online schedules and
the flight's online learner take it through :meth:`~evdepth.train.recurrent.RecurrentSchedule.learning_step`,
which passes Lightning's backward and clip and adds the DDP ranks' decision and the non-finite checks; the
benchmarks (``evdepth-bench``'s pipeline view, ``jobs/bench_online.py``, ``jobs/check_loss_curve.py``) run
:func:`learning_step`, the whole step in plain torch.

The optional phase timer (:mod:`evdepth.phase_timer`) times :data:`STEP_PHASES`: ``net_forward``,
``flow``, ``cm_loss``, ``geo_loss``, ``guard`` (the last two where computed), ``backward`` (zeroing the
gradients and the backward pass) and ``optimizer`` (clip, step, detach). This module imports neither
Lightning nor MLflow.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import InitVar, dataclass

import torch
from torch import Tensor, nn

from evdepth.backends import CMBackend
from evdepth.checks import check_choice, check_int, check_number, check_positive
from evdepth.errors import input_error
from evdepth.events.batch import EventBatch
from evdepth.geometry.consistency import GEO_DIRECTIONS
from evdepth.loss.supervised import scale_invariant_depth_loss
from evdepth.loss.window import WindowLoss, window_loss
from evdepth.phase_timer import NO_TIMER, PhaseTimer

#: The phases a step's timer sees, in order (``geo_loss`` and ``guard`` only where their weight is not 0).
STEP_PHASES = ("net_forward", "flow", "cm_loss", "geo_loss", "guard", "backward", "optimizer")


@dataclass
class LearningConfig:
    """The settings of a schedule's learning steps: its optimiser (the ``schedule`` config group) and its loss
    (the ``loss`` group); built from the config by :func:`evdepth.train.job_settings.learning_config`.

    Attributes:
        lr: Adam learning rate.
        grad_clip: gradient-norm clip per learning step (None or 0: no clipping).
        geo_weight: λ of ``L_CM + λ·L_geo``.
        window: T, bins per loss window (one learning step per window).
        base: half-width in bins of the CM references an event contributes to.
        guard_weight: μ of the warp-out guard (``loss.guard.weight``; 0: the paper's loss).
        guard_rotation, guard_translation: the guard's bounds per bin (``loss.guard.max_rotation`` [rad],
            ``loss.guard.max_translation`` [share of the depth], :func:`motion_bound_penalty`); None where
            ``guard_weight`` is 0.
        geo_direction: which depth map of a consecutive pair L_geo projects into the other's view
            (``loss.geo_direction``, :data:`~evdepth.geometry.consistency.GEO_DIRECTIONS`).
        variant: what the network learns from (``schedule.variant``, offline only for the two diagnostics):
            ``"self_supervised"`` (the CM loss, the default), ``"supervised_depth"`` (the supervised ceiling:
            the scale-invariant log error to GT depth, :func:`scale_invariant_depth_loss`; the CM terms are
            still computed and logged) or ``"gt_pose"`` (the poses of the CM loss are the GT relative poses,
            so only depth is learned from events).
        fused_adam: Adam's fused kernel (``schedule.fused_adam``; ``torch.optim.Adam(fused=True)``, on CPU and
            CUDA): one update over all parameters instead of a loop of per-tensor ops, the same update up to
            float rounding (docs/design.md §12); False: PyTorch's default implementation.
        sources: the config key of each field, named by the errors (default ``schedule.<field>``; e.g. the
            pretrain stage's lr is ``schedule.pretrain.lr``). Not stored.
    """

    lr: float
    grad_clip: float | None
    geo_weight: float
    window: int
    base: int
    guard_weight: float
    guard_rotation: float | None
    guard_translation: float | None
    geo_direction: str
    variant: str
    fused_adam: bool
    sources: InitVar[Mapping[str, str] | None] = None

    def __post_init__(self, sources: Mapping[str, str] | None) -> None:
        def key(name: str) -> str:
            return (sources or {}).get(name, f"schedule.{name}")

        check_number(key("lr"), "lr", self.lr, low=0)
        check_number(key("grad_clip"), "grad_clip", self.grad_clip, low=0, allow_none=True)
        check_number(key("geo_weight"), "geo_weight", self.geo_weight, low=0)
        check_number("loss.guard.weight", "weight", self.guard_weight, low=0)
        if self.guard_weight > 0:
            check_positive("loss.guard.max_rotation", "max_rotation", self.guard_rotation)
            check_positive("loss.guard.max_translation", "max_translation", self.guard_translation)
        for name in ("window", "base"):
            check_int(key(name), name, getattr(self, name), low=1)
        check_choice(key("variant"), "variant", self.variant, VARIANTS)
        check_choice(key("geo_direction"), "geo_direction", self.geo_direction, GEO_DIRECTIONS)
        if not isinstance(self.fused_adam, bool):
            raise input_error(key("fused_adam"), "fused_adam", "true or false", repr(self.fused_adam))


#: What a schedule can learn from (:attr:`LearningConfig.variant`).
VARIANTS = ("self_supervised", "supervised_depth", "gt_pose")


def forward_window(net: nn.Module, frames: Tensor) -> tuple[Tensor, Tensor]:
    """Step ``net`` through the T bins of ``frames`` (B, T, 2, H, W), its hidden state carried.

    Returns depths (B, T, 1, H, W) and poses (B, T, 6). A net with its own ``forward_window`` (the
    time-batched window of ``DepthPoseNet``, docs/design.md §12) runs that instead of T calls.
    """
    if hasattr(net, "forward_window"):
        return net.forward_window(frames)
    depths, poses = [], []
    for k in range(frames.shape[1]):
        depth, pose = net(frames[:, k])
        depths.append(depth)
        poses.append(pose)
    return torch.stack(depths, dim=1), torch.stack(poses, dim=1)


def learning_loss(
    depths: Tensor,
    poses: Tensor,
    K: Tensor,
    events: EventBatch,
    backend: CMBackend,
    learning: LearningConfig,
    gt_depths: Tensor | None = None,
    gt_poses: Tensor | None = None,
    *,
    own_cm_loss: bool = True,
    timer: PhaseTimer = NO_TIMER,
) -> WindowLoss:
    """The window's loss terms for :attr:`LearningConfig.variant`, with the settings of ``learning``.

    ``depths`` (B, T, 1, H, W), ``poses`` (B, T, 6), ``K`` (B, 3, 3) [px] and ``events`` as for
    :func:`~evdepth.loss.window.window_loss` (``own_cm_loss``, ``timer``: as there). ``gt_depths``
    (B, T, H, W) [m] at the window's end edges and ``gt_poses`` (B, T, 6) are the window's GT, needed by the
    ``supervised_depth`` and ``gt_pose`` variants (a clear error without them).
    """
    variant = learning.variant
    needed = {"supervised_depth": gt_depths, "gt_pose": gt_poses}
    if variant in needed and needed[variant] is None:
        raise input_error(
            "schedule.variant", "variant", "GT depth and relative poses in the batches", variant
        )
    if variant == "gt_pose":
        poses = gt_poses.to(poses.dtype)
    terms = window_loss(
        depths,
        poses,
        K,
        events,
        backend,
        base=learning.base,
        geo_weight=learning.geo_weight,
        guard_weight=learning.guard_weight,
        guard_rotation=learning.guard_rotation,
        guard_translation=learning.guard_translation,
        geo_direction=learning.geo_direction,
        own_cm_loss=own_cm_loss,
        timer=timer,
    )
    if variant == "supervised_depth":
        terms.total = scale_invariant_depth_loss(depths, gt_depths.to(depths.dtype))
    return terms


def _plain_backward(loss: Tensor) -> None:
    loss.backward()


def optimizer_step(
    net: nn.Module,
    optimizer: torch.optim.Optimizer,
    loss: Tensor,
    grad_clip: float | None,
    *,
    backward: Callable[[Tensor], None] = _plain_backward,
    clip: Callable[[float], None] | None = None,
    check_gradients: Callable[[], None] | None = None,
    timer: PhaseTimer = NO_TIMER,
) -> None:
    """Backward, gradient-norm clip, the optimiser's step, detach: the learning half of a step.

    Args:
        net: the network (``detach()``: its recurrent state leaves the graph afterwards).
        optimizer: the optimiser of ``net``'s parameters (a Lightning optimiser under the schedules).
        loss: the window's scalar loss.
        grad_clip: the gradient-norm bound (None or 0: no clipping).
        backward: runs the backward pass of ``loss`` (default ``loss.backward()``; the schedules: Lightning's
            ``manual_backward``).
        clip: clips the gradients' norm to its argument (default ``torch.nn.utils.clip_grad_norm_`` over
            ``net``'s parameters; the schedules: Lightning's ``clip_gradients``).
        check_gradients: called between backward and clip, e.g. to refuse non-finite gradients by raising.
        timer: times ``backward`` (zeroing the gradients, backward) and ``optimizer`` (clip, step, detach).
    """
    with timer.measure("backward"):
        optimizer.zero_grad(set_to_none=True)
        backward(loss)
    if check_gradients is not None:
        check_gradients()
    with timer.measure("optimizer"):
        if grad_clip:
            if clip is None:
                torch.nn.utils.clip_grad_norm_(net.parameters(), grad_clip)
            else:
                clip(grad_clip)
        optimizer.step()
        net.detach()


def learning_step(
    net: nn.Module,
    optimizer: torch.optim.Optimizer,
    backend: CMBackend,
    learning: LearningConfig,
    frames: Tensor,
    K: Tensor,
    events: EventBatch,
    *,
    own_cm_loss: bool = True,
    backward: Callable[[Tensor], None] = _plain_backward,
    timer: PhaseTimer = NO_TIMER,
) -> WindowLoss:
    """One whole learning step on a window in plain torch (module docstring): forward, loss, backward, clip,
    step, detach; returns the window's loss terms (computed before the step).

    ``frames`` (B, T, 2, H, W) are the window's count frames, ``K`` (B, 3, 3) [px] and ``events`` its events
    (bins relative to the window); the loss is that of ``learning`` (self-supervised: no GT).
    """
    with timer.measure("net_forward"):
        depths, poses = forward_window(net, frames)
    terms = learning_loss(depths, poses, K, events, backend, learning, own_cm_loss=own_cm_loss, timer=timer)
    optimizer_step(net, optimizer, terms.total, learning.grad_clip, backward=backward, timer=timer)
    return terms
