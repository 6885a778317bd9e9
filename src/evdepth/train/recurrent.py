"""What every training schedule shares: a recurrent network stepped bin by bin, TBPTT learning steps.

docs/design.md §6: the network keeps its hidden state across bins; after every loss window of T bins there
is one backward pass and one optimiser step, then the state is detached (not reset); it is reset at
the start of every new sequence. Schedules use Lightning's manual optimisation
(``automatic_optimization = False``) so that one training batch can hold several TBPTT steps. The step
itself and the schedule settings (:class:`~evdepth.train.step.LearningConfig`) live in
:mod:`evdepth.train.step`.

Under data parallelism (DDP) every rank must take part in every gradient all-reduce, so the ranks
agree on each learning step first (:meth:`RecurrentSchedule.learning_step`).

Non-finite values stop the run: the schedules check the network outputs, flows and loss terms of every
window (:meth:`RecurrentSchedule.check_finite`) and :meth:`~RecurrentSchedule.learning_step` the gradients,
before anything reaches the optimiser; a :class:`NonFiniteError` names the step and the tensor.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import lightning as L
import numpy as np
import torch
from torch import Tensor, nn

from evdepth.backends import CMBackend
from evdepth.errors import input_error
from evdepth.events.batch import EventBatch
from evdepth.loss.window import WindowLoss
from evdepth.train.step import LearningConfig, forward_window, learning_loss, optimizer_step
from evdepth.viz import depth_rgb, events_rgb


class NonFiniteError(RuntimeError):
    """Training produced NaN or inf (network outputs, flows, losses, gradients, or weights to be saved); the
    message names the step and the tensor."""


def window_values(depths: Tensor, poses: Tensor, terms: WindowLoss) -> dict[str, Tensor]:
    """The tensors of a loss window :meth:`RecurrentSchedule.check_finite` checks, by name: the network
    outputs (depths (B, T, 1, H, W), poses (B, T, 6)), the flows (B, T, 2, H, W) and the loss terms."""
    return {
        "depths": depths,
        "poses": poses,
        "flows": terms.flows,
        "loss": terms.total,
        "cm": terms.cm,
        "geo": terms.geo,
        "guard": terms.guard,
    }


def _describe_non_finite(values: Mapping[str, Tensor]) -> str:
    """``"flows (2, 5, 2, 48, 64): 12 NaN, 0 inf of 61440"`` for each tensor of ``values``."""
    return "; ".join(
        f"{name} {tuple(t.shape)}: {int(t.isnan().sum())} NaN, {int(t.isinf().sum())} inf of {t.numel()}"
        for name, t in values.items()
    )


class RecurrentSchedule(L.LightningModule):
    """Base Lightning module: a recurrent depth/pose net, a CM backend and TBPTT learning steps.

    Args:
        net: the network (``DepthPoseNet`` interface: ``depth, pose = net(frame)``, ``reset``, ``detach``).
        backend: the CM warp-and-splat backend.
        learning: optimisation settings.
    """

    def __init__(self, net: nn.Module, backend: CMBackend, learning: LearningConfig) -> None:
        super().__init__()
        self.automatic_optimization = False
        self.net = net
        self.backend = backend
        self.learning = learning
        self.preview: dict[str, np.ndarray] = {}
        #: What checkpoints record about the job (``run_id``: its MLflow run or None; ``config``: its resolved
        #: config as plain containers), checked when it is resumed (:mod:`evdepth.train.checkpoints`).
        self.job: dict[str, Any] = {}

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["evdepth"] = {
            "schedule": type(self).__name__,
            "net": type(self.net).__name__,
            "learning": vars(self.learning).copy(),
            **self.job,
        }

    def configure_optimizers(self) -> torch.optim.Optimizer:
        return torch.optim.Adam(self.net.parameters(), lr=self.learning.lr, fused=self.learning.fused_adam)

    def forward_window(self, frames: Tensor) -> tuple[Tensor, Tensor]:
        """Step the net through the T bins of ``frames`` (B, T, 2, H, W): depths (B, T, 1, H, W), poses
        (B, T, 6) (:func:`~evdepth.train.step.forward_window`)."""
        return forward_window(self.net, frames)

    def window_loss(
        self,
        depths: Tensor,
        poses: Tensor,
        K: Tensor,
        events: EventBatch,
        gt_depths: Tensor | None = None,
        gt_poses: Tensor | None = None,
    ) -> WindowLoss:
        """The window's loss terms for :attr:`LearningConfig.variant`
        (:func:`~evdepth.train.step.learning_loss`; ``gt_depths`` (B, T, H, W) [m] and ``gt_poses``
        (B, T, 6): the window's GT, for the diagnostics)."""
        return learning_loss(depths, poses, K, events, self.backend, self.learning, gt_depths, gt_poses)

    def check_finite(self, values: Mapping[str, Tensor], where: str) -> None:
        """Stop the run with a :class:`NonFiniteError` if a tensor of ``values`` holds NaN or inf.

        ``where`` names the step (e.g. "after 12 learning steps (epoch 0, batch 6, window 1)"). Checked before
        the backward pass: a NaN flow or depth must never reach the CM op or the sampler's backward. Under
        DDP the ranks decide together, so that all stop at the same step instead of the healthy ranks
        waiting for the failed one in the next gradient all-reduce.
        """
        finite = torch.stack([torch.isfinite(t).all() for t in values.values()]).all()
        stop = not bool(finite)
        if self.trainer.world_size > 1:
            stop = self.trainer.strategy.reduce_boolean_decision(stop, all=False)
        if stop:
            bad = {name: t for name, t in values.items() if not bool(torch.isfinite(t).all())}
            found = _describe_non_finite(bad) if bad else "on another rank"
            raise NonFiniteError(
                f"non-finite values {where}: {found} (lower schedule.lr or model.pose_scale / depth_scale)"
            )

    def _check_gradients(self, where: str) -> None:
        """A :class:`NonFiniteError` naming the first parameter whose gradient holds NaN or inf (after the
        backward pass; under DDP the gradients are all-reduced, so every rank decides alike)."""
        grads = {name: p.grad for name, p in self.net.named_parameters() if p.grad is not None}
        if not grads or bool(torch.stack([torch.isfinite(g).all() for g in grads.values()]).all()):
            return
        name, grad = next((n, g) for n, g in grads.items() if not bool(torch.isfinite(g).all()))
        raise NonFiniteError(
            f"non-finite gradients {where}: {_describe_non_finite({f'grad of {name}': grad})}"
        )

    def learning_step(
        self,
        loss: Tensor,
        outputs: Sequence[Tensor] = (),
        where: str = "in a learning step",
        gradients_of: nn.Module | None = None,
    ) -> bool:
        """One TBPTT step: backward, gradient clip, Adam step, then detach the recurrent state
        (:func:`~evdepth.train.step.optimizer_step` with Lightning's backward and clip).

        Args:
            loss: the window's scalar loss.
            outputs: the network outputs the loss was computed from (depths, poses): the graph a rank
                without a gradient path backpropagates a zero through under DDP.
            where: the step, named by the error if the gradients are not finite (:class:`NonFiniteError`;
                no optimiser step is taken then).
            gradients_of: the copy of the net (same architecture) whose forward passes the loss was
                computed from, if not ``self.net`` (evdepth-fly's asynchronous learner): after the
                backward its gradients are moved to ``self.net``'s parameters, which the check, the clip
                and the optimiser then see; the copy keeps none.

        Returns False (and skips the step) when the loss has no gradient path (e.g. a window whose
        loss is a constant), so no optimiser step is taken on a zero gradient. Under DDP the ranks
        decide together: if any rank's loss has a gradient path, every rank runs backward and steps —
        a rank without one backpropagates ``0 · Σ outputs``, so its DDP hooks join the all-reduce with
        zero gradients (the step is then the mean over ranks of the gradients, zero counted for it) —
        and if none has, all skip. Deciding alone would leave one rank waiting in the all-reduce forever.
        """
        has_path = loss.requires_grad
        step = has_path
        if self.trainer.world_size > 1:
            step = self.trainer.strategy.reduce_boolean_decision(has_path, all=False)
        if step:
            if not has_path:
                connected = [o for o in outputs if o.requires_grad]
                if not connected:
                    raise input_error(
                        "learning_step",
                        "outputs",
                        "the network outputs of the window (needed under DDP when this rank's loss has "
                        "no gradient path but another rank's has)",
                        "none with a gradient path",
                    )
                loss = sum(o.sum() for o in connected) * 0.0
            opt = self.optimizers()

            def backward(loss: Tensor) -> None:
                self.manual_backward(loss)
                if gradients_of is not None:
                    move_gradients(gradients_of, self.net)

            optimizer_step(
                self.net,
                opt,
                loss,
                self.learning.grad_clip,
                backward=backward,
                clip=lambda bound: self.clip_gradients(
                    opt, gradient_clip_val=bound, gradient_clip_algorithm="norm"
                ),
                check_gradients=lambda: self._check_gradients(where),
            )
        else:
            self.net.detach()
        return step

    @torch.no_grad()
    def make_preview(
        self, terms: WindowLoss, depths: Tensor, events: EventBatch, gt_depth: Tensor | None = None
    ) -> dict[str, np.ndarray]:
        """RGB images of window 0: IWE at the last reference without / with the predicted warp, depth."""
        still, _ = self.backend.warp_splat(
            *events.cm_args(terms.flows.dtype), torch.zeros_like(terms.flows), self.learning.base
        )
        r = terms.iwe.shape[2] - 1
        iwe_before = still[0, :, r].float().cpu().numpy()
        iwe_after = terms.iwe[0, :, r].float().cpu().numpy()
        scale = max(
            float(np.percentile(iwe_before[iwe_before > 0], 99)) if np.any(iwe_before > 0) else 1.0, 1e-6
        )
        images = {
            "iwe_no_warp": events_rgb(iwe_before, max_count=scale),
            "iwe_warped": events_rgb(iwe_after, max_count=scale),
            "depth_pred": depth_rgb(depths[0, -1, 0].float().cpu().numpy()),
        }
        if gt_depth is not None:
            images["depth_gt"] = depth_rgb(gt_depth[0].float().cpu().numpy())
        return images


def move_gradients(source: nn.Module, target: nn.Module) -> None:
    """Give ``target``'s parameters the gradients of ``source``'s (a copy of the same architecture), the
    tensors themselves (no copy); ``source``'s are set to None."""
    for s, t in zip(source.parameters(), target.parameters(), strict=True):
        t.grad, s.grad = s.grad, None


def recurrent_state(net: nn.Module) -> Tensor | None:
    """The net's hidden state (``DepthPoseNet.hidden``: (B, C, H/8, W/8)), detached; None if it has none."""
    hidden = getattr(net, "hidden", None)
    return hidden.detach() if isinstance(hidden, Tensor) else None


def restore_recurrent_state(net: nn.Module, hidden: Tensor | None) -> None:
    """Put a hidden state saved by :func:`recurrent_state` back into ``net`` (None: reset).

    A net without a ``restore(hidden)`` method (``DepthPoseNet`` has one) is reset instead, with a
    warning (the resumed stream then restarts its memory at the resume point, as at the start of a
    sequence).
    """
    if hidden is None:
        net.reset()
    elif callable(getattr(net, "restore", None)):
        net.restore(hidden)
    else:
        warnings.warn(
            f"{type(net).__name__} has no settable hidden state: reset at the resume point", stacklevel=2
        )
        net.reset()
