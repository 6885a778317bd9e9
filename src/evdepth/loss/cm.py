"""The contrast-maximization loss on images of warped events and timestamps, and RSAT (docs/design.md §4).

``iwe[b, c, r]`` is the (bilinearly splatted) count of events of polarity c warped to reference r and
``iwt[b, c, r]`` the same with each event weighted by ``1 - |r - z| / base``. Their ratio is the per-pixel
average timestamp weight; the loss is the sum of its squares normalised by the number of active pixels, so
that sharper images (events from many times stacked on few pixels) give lower values.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from evdepth.errors import input_error

if TYPE_CHECKING:
    from evdepth.backends import CMBackend

#: Default numerical guard of docs/design.md §4 (added to iwe per pixel, to the active-pixel count and the
#: RSAT denominator).
DEFAULT_EPS = 1e-9


def _check_images(iwe: torch.Tensor, iwt: torch.Tensor) -> None:
    if iwe.dim() != 5 or iwe.shape[1] != 2:
        raise input_error("cm_loss", "iwe", "shape (B, 2, T+1, H, W)", tuple(iwe.shape))
    if iwt.shape != iwe.shape:
        raise input_error("cm_loss", "iwt", f"shape {tuple(iwe.shape)} like iwe", tuple(iwt.shape))


class _SquaredAverageTimestamps(torch.autograd.Function):
    """``L[b, r]`` with a hand-written backward: four passes over the images instead of autograd's ten
    (``pow``, ``div`` and their backward nodes), a sizeable part of the kernel backend's whole forward +
    loss + backward (docs/benchmarks.md §5). Gradients (``n`` is a constant):
    ``dL/d iwt = 2 avg / (iwe + eps) / (n + eps)``, ``dL/d iwe = -avg * dL/d iwt``."""

    @staticmethod
    def forward(ctx, iwe: torch.Tensor, iwt: torch.Tensor, eps: float) -> torch.Tensor:
        batch_size, _, num_references = iwe.shape[:3]
        denominator = iwe + eps
        average = iwt / denominator
        # Pixels with iwe_0 + iwe_1 > 0 per (b, r): sign() then relu_() is that indicator as floats (1 for a
        # positive sum, else 0), which sums in one fast pass (a bool mask and its sum is slower).
        indicator = torch.sign(iwe[:, 0] + iwe[:, 1]).relu_()
        count = indicator.reshape(batch_size, num_references, -1).sum(-1) + eps  # (B, T+1)
        # Σ avg² over (c, y, x): per (b, c, r) a dot product of the image with itself, one pass (a batched
        # matrix product; a product and a sum is slower).
        pixels = average.reshape(batch_size * 2 * num_references, 1, -1)
        squares = torch.bmm(pixels, pixels.transpose(1, 2)).reshape(batch_size, 2, num_references).sum(1)
        ctx.save_for_backward(average, denominator, count)
        return squares / count

    @staticmethod
    @torch.autograd.function.once_differentiable  # a second derivative raises instead of being wrong
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor | None, None]:
        average, denominator, count = ctx.saved_tensors
        scale = (2 * grad / count)[:, None, :, None, None]  # (B, 1, T+1, 1, 1)
        grad_iwt = torch.div(average, denominator).mul_(scale)
        grad_iwe = torch.mul(grad_iwt, average).neg_() if ctx.needs_input_grad[0] else None
        return grad_iwe, grad_iwt if ctx.needs_input_grad[1] else None, None


def cm_loss_per_reference(
    iwe: torch.Tensor, iwt: torch.Tensor, eps: float = DEFAULT_EPS, backend: CMBackend | None = None
) -> torch.Tensor:
    """``L[b, r]`` of docs/design.md §4, shape (B, T+1), from ``iwe``, ``iwt`` (B, 2, T+1, H, W).

    ``avg_c = iwt_c / (iwe_c + eps)``; ``n`` = number of pixels with ``iwe_0 + iwe_1 > 0`` (a constant for
    autograd); ``L = (Σ avg_0² + Σ avg_1²) / (n + eps)``. Differentiable w.r.t. ``iwe`` and ``iwt`` (first
    order). ``backend``, the backend that made the images, may compute it itself (``CMBackend.own_cm_loss``:
    the kernel backend's compiled loss on CPU, equal up to the summation order); None: the shared loss.
    """
    return _loss(iwe, iwt, eps, backend, mean=False)


def cm_loss(
    iwe: torch.Tensor, iwt: torch.Tensor, eps: float = DEFAULT_EPS, backend: CMBackend | None = None
) -> torch.Tensor:
    """The CM loss, a scalar: the mean of :func:`cm_loss_per_reference` over windows b and references r
    (``backend``: as there; its own loss may take the mean in the same op)."""
    return _loss(iwe, iwt, eps, backend, mean=True)


def _loss(
    iwe: torch.Tensor, iwt: torch.Tensor, eps: float, backend: CMBackend | None, mean: bool
) -> torch.Tensor:
    """The backend's own loss where it has one for these images, else the shared one; its mean if ``mean``."""
    _check_images(iwe, iwt)
    own = None if backend is None else backend.own_cm_loss(iwe, iwt, eps, mean)
    if own is not None:
        return own
    per_reference = _SquaredAverageTimestamps.apply(iwe, iwt, eps)
    return per_reference.mean() if mean else per_reference


def rsat(
    xy: torch.Tensor,
    z: torch.Tensor,
    bin: torch.Tensor,
    p: torch.Tensor,
    batch: torch.Tensor,
    flows: torch.Tensor,
    backend: object,
    eps: float = DEFAULT_EPS,
) -> torch.Tensor:
    """Ratio of squared average timestamps per window, shape (B,); lower is sharper, < 1 beats no motion.

    RSAT[b] = L[b, T] with ``flows`` / (L[b, T] with zero flow + eps), both computed with ``base = T`` (every
    event of the window contributes to the last reference r = T), T = ``flows.shape[1]``. Inputs are those
    of ``warp_splat`` (docs/design.md §3). ``backend`` is a backend object or a name for
    :func:`evdepth.backends.get_backend`. Take ``.mean()`` for a dataset figure; wrap the call in
    ``torch.no_grad()`` when it is only evaluated (otherwise it is differentiable w.r.t. ``flows``).
    A window without any event inside the image has RSAT 0.
    """
    if isinstance(backend, str):
        from evdepth.backends import get_backend

        backend = get_backend(backend)
    if not isinstance(flows, torch.Tensor) or flows.dim() != 5:
        found = tuple(flows.shape) if isinstance(flows, torch.Tensor) else type(flows).__name__
        raise input_error("rsat", "flows", "a tensor of shape (B, T, 2, H, W)", found)
    base = int(flows.shape[1])  # base = T: every event of the window reaches the last reference
    # [:, -1] selects the last reference r = T.
    iwe, iwt = backend.warp_splat(xy, z, bin, p, batch, flows, base)
    predicted = cm_loss_per_reference(iwe, iwt, eps, backend)[:, -1]
    with torch.no_grad():
        still_images = backend.warp_splat(xy, z, bin, p, batch, torch.zeros_like(flows), base)
        still = cm_loss_per_reference(*still_images, eps, backend)[:, -1]
    return predicted / (still + eps)
