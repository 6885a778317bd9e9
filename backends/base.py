"""The interface every CM backend implements, and the input handling they all share (docs/design.md §3)."""

from __future__ import annotations

import abc

import torch

from evdepth.backends.inputs import CMShape, check_base, check_motion, validate_cm_inputs


class CMBackend(abc.ABC):
    """A CM warp-and-splat implementation, selected by :func:`evdepth.backends.get_backend`.

    :meth:`warp_splat` validates the inputs once, for every backend alike, detaches the event tensors
    (gradients flow to ``flows`` only) and hands over to the backend's :meth:`_warp_splat`.
    """

    name: str

    def __init__(self, motion: str = "iterative") -> None:
        self.motion = check_motion(motion, source=f"{self.name} backend")

    def warp_splat(
        self,
        xy: torch.Tensor,
        z: torch.Tensor,
        bin: torch.Tensor,
        p: torch.Tensor,
        batch: torch.Tensor,
        flows: torch.Tensor,
        base: int,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Warp every event to the references r = 0 … T and splat it; returns ``(iwe, iwt)``.

        Arguments as in docs/design.md §3: ``xy`` (N, 2) px, ``z`` (N,) bin time, ``bin`` (N,) int64,
        ``p`` (N,) ±1, ``batch`` (N,) int64, ``flows`` (B, T, 2, H, W) px/bin, ``base`` the contribution
        half-width in bins. ``iwe`` and ``iwt`` are (B, 2, T+1, H, W), channels (neg, pos). Gradients flow
        to ``flows`` only.
        """
        shape = self._validate_inputs(xy, z, bin, p, batch, flows, base)
        base = check_base(base)
        return self._warp_splat(xy.detach(), z.detach(), bin, p.detach(), batch, flows, base, shape)

    def own_cm_loss(
        self, iwe: torch.Tensor, iwt: torch.Tensor, eps: float, mean: bool = False
    ) -> torch.Tensor | None:
        """The backend's own implementation of the CM loss per reference, (B, T+1), or with ``mean`` of its
        mean over windows and references (0-dim), on images it made (``cm_loss_per_reference`` and
        ``cm_loss`` of :mod:`evdepth.loss` call it when given the backend), or None for the shared one. Any
        implementation computes docs/design.md §4 exactly, up to float rounding."""
        return None

    def _validate_inputs(self, xy, z, bin, p, batch, flows, base) -> CMShape:
        """:func:`~evdepth.backends.inputs.validate_cm_inputs`; a backend may override it with a faster check
        that accepts exactly the same inputs and raises the same errors."""
        return validate_cm_inputs(xy, z, bin, p, batch, flows, base)

    @abc.abstractmethod
    def _warp_splat(
        self,
        xy: torch.Tensor,
        z: torch.Tensor,
        bin: torch.Tensor,
        p: torch.Tensor,
        batch: torch.Tensor,
        flows: torch.Tensor,
        base: int,
        shape: CMShape,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The backend's own work on validated inputs (event tensors detached, ``base`` checked)."""
