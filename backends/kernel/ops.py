"""torch custom ops ``evdepth::warp_splat``, ``evdepth::cm_loss`` and their backwards (docs/design.md §3, §4).

``warp_splat(xy, z, bin, p, batch, flows, base, grain, linear) -> (iwe, iwt, positions, valid, order)``:

- inputs as in docs/design.md §3 (``xy`` (N, 2), ``z``/``p`` (N,) of flows' dtype, ``bin``/``batch`` (N,)
  int64, ``flows`` (B, T, 2, H, W) float32/float64 in px/bin), ``base`` >= 1, ``grain`` the fewest events per
  CPU task (it does not change the results, which are bit-identical for any grain and thread count),
  ``linear`` the motion model (False: iterative, True: linear);
- outputs ``iwe``, ``iwt`` (B, 2, T+1, H, W), differentiable w.r.t. ``flows``; ``positions`` ((T+1) * N * 2
  values, shape (T+1, N, 2)), ``valid`` (N,) bool (False: masked or starting outside) and ``order`` (int32)
  are saved for the analytic backward and are not differentiable. ``positions`` and ``order`` are each device
  op's own state for its backward: the CUDA op stores event n's (x, y) at reference r in ``positions[r, n]``
  (zero for masked events) and needs no order (its ``order`` is empty, taken back and ignored by its
backward); the CPU op stores, per reference, a row of
  x and a row of y of its events in its processing order, and in ``order`` (N + T + 1 values) that order, the
  events sorted by bin and row band, then the bin offsets, so that its backward does not sort again (see
  ``cm_cpu.cpp``).

``cm_loss(iwe, iwt, eps) -> (loss, count)``: the CM loss per reference (docs/design.md §4) on those images, in
one compiled pass forward and one backward (CPU only; the kernel backend's ``own_cm_loss``), differentiable
w.r.t. ``iwe`` and ``iwt`` (first order). Its backward writes both gradients interleaved per pixel into one
(B, 2, T+1, H, W, 2) tensor and passes on its two halves (strided views); ``warp_splat``'s backward
recognises such a pair and reads it in place (``warp_splat_backward_interleaved``: the CPU adjoint reads a
cell row of both with one load; NOTES.md, step 35). Any other pair of gradients is read planar, as before.

The implementation runs the C++ op for CPU tensors and the CUDA op for CUDA tensors, both through the same
interface (five outputs forward, ``order`` passed back to the backward); each is compiled on first use (see
:mod:`evdepth.backends.kernel.loader`). Fake kernels give the output shapes, so the ops work under
``torch.compile`` and pass ``torch.library.opcheck``.
"""

from __future__ import annotations

import types

import torch
from torch import Tensor

from evdepth.backends.kernel import loader


def _extension(flows: Tensor) -> types.ModuleType:
    if flows.device.type == "cpu":
        return loader.cpu_extension()
    if flows.device.type == "cuda":
        return loader.cuda_extension()
    raise loader.KernelBuildError(f"evdepth::warp_splat has no kernel for device type '{flows.device.type}'")


@torch.library.custom_op("evdepth::warp_splat", mutates_args=())
def warp_splat(
    xy: Tensor,
    z: Tensor,
    bin: Tensor,
    p: Tensor,
    batch: Tensor,
    flows: Tensor,
    base: int,
    grain: int,
    linear: bool,
) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
    args = [t.contiguous() for t in (xy, z, bin, p, batch, flows)]
    iwe, iwt, positions, valid, order = _extension(flows).forward(*args, base, grain, linear)
    return iwe, iwt, positions, valid, order


@warp_splat.register_fake
def _warp_splat_fake(xy, z, bin, p, batch, flows, base, grain, linear):
    num_windows, num_bins, _, height, width = flows.shape
    image = (num_windows, 2, num_bins + 1, height, width)
    n = xy.shape[0]
    cpu_order = (n + num_bins + 1,)  # the sorted events, then the bin offsets; the CUDA op's is empty
    return (
        flows.new_empty(image),
        flows.new_empty(image),
        flows.new_empty((num_bins + 1, n, 2)),
        flows.new_empty((n,), dtype=torch.bool),
        flows.new_empty((0,) if flows.device.type == "cuda" else cpu_order, dtype=torch.int32),
    )


@torch.library.custom_op("evdepth::warp_splat_backward", mutates_args=())
def warp_splat_backward(
    grad_iwe: Tensor,
    grad_iwt: Tensor,
    xy: Tensor,
    z: Tensor,
    bin: Tensor,
    p: Tensor,
    batch: Tensor,
    flows: Tensor,
    positions: Tensor,
    valid: Tensor,
    order: Tensor,
    base: int,
    grain: int,
    linear: bool,
) -> Tensor:
    saved = (grad_iwe, grad_iwt, xy, z, bin, p, batch, flows, positions, valid, order)
    return _extension(flows).backward(*[t.contiguous() for t in saved], base, grain, linear)


@warp_splat_backward.register_fake
def _warp_splat_backward_fake(
    grad_iwe, grad_iwt, xy, z, bin, p, batch, flows, positions, valid, order, base, grain, linear
):
    return flows.new_empty(flows.shape)


@torch.library.custom_op("evdepth::warp_splat_backward_interleaved", mutates_args=())
def warp_splat_backward_interleaved(
    grad_pairs: Tensor,
    xy: Tensor,
    z: Tensor,
    bin: Tensor,
    p: Tensor,
    batch: Tensor,
    flows: Tensor,
    positions: Tensor,
    valid: Tensor,
    order: Tensor,
    base: int,
    grain: int,
    linear: bool,
) -> Tensor:
    """``warp_splat_backward`` from d loss / d iwe and d loss / d iwt interleaved per pixel, ``grad_pairs``
    (B, 2, T+1, H, W, 2), ``[..., 0]`` = d loss / d iwe (CPU): the same result, bit for bit."""
    saved = (grad_pairs, xy, z, bin, p, batch, flows, positions, valid, order)
    return loader.cpu_extension().backward_interleaved(*[t.contiguous() for t in saved], base, grain, linear)


@warp_splat_backward_interleaved.register_fake
def _warp_splat_backward_interleaved_fake(
    grad_pairs, xy, z, bin, p, batch, flows, positions, valid, order, base, grain, linear
):
    return flows.new_empty(flows.shape)


#: Interleaved gradients have fewer elements than this: the CPU op indexes them with 32-bit offsets.
_PAIR_ELEMENT_LIMIT = 2**31 - 1


def _interleaved_pairs(grad_iwe: Tensor, grad_iwt: Tensor) -> Tensor | None:
    """The (B, 2, T+1, H, W, 2) CPU tensor whose two halves ``[..., 0]``, ``[..., 1]`` are ``grad_iwe`` and
    ``grad_iwt`` (the compiled CM loss's backward returns them so), or None for any other pair."""
    base = grad_iwe._base
    if base is None or grad_iwt._base is not base or base.device.type != "cpu" or not base.is_contiguous():
        return None
    halves = base.shape == (*grad_iwe.shape, 2) and grad_iwt.shape == grad_iwe.shape
    strides = grad_iwe.stride() == grad_iwt.stride() == base.stride()[:-1]
    offsets = grad_iwe.storage_offset() == base.storage_offset() == grad_iwt.storage_offset() - 1
    return base if halves and strides and offsets and base.numel() < _PAIR_ELEMENT_LIMIT else None


def _setup_context(ctx, inputs, output) -> None:
    xy, z, bin, p, batch, flows, base, grain, linear = inputs
    _, _, positions, valid, order = output
    ctx.save_for_backward(xy, z, bin, p, batch, flows, positions, valid, order)
    ctx.base, ctx.grain, ctx.linear = base, grain, linear
    ctx.mark_non_differentiable(positions, valid, order)
    # No zero-filled gradients for the non-differentiable outputs: positions alone is (T+1) * N * 2 values,
    # which autograd would otherwise fill with zeros at every backward (figures: NOTES.md, step 18).
    ctx.set_materialize_grads(False)


def _backward(ctx, grad_iwe, grad_iwt, grad_positions, grad_valid, grad_order):
    xy, z, bin, p, batch, flows, positions, valid, order = ctx.saved_tensors
    grad_flows = None
    if ctx.needs_input_grad[5]:
        image = (flows.shape[0], 2, flows.shape[1] + 1, flows.shape[3], flows.shape[4])
        if grad_iwe is None:
            grad_iwe = flows.new_zeros(image)
        if grad_iwt is None:
            grad_iwt = flows.new_zeros(image)
        state = (xy, z, bin, p, batch, flows, positions, valid, order, ctx.base, ctx.grain, ctx.linear)
        pairs = _interleaved_pairs(grad_iwe, grad_iwt)
        if pairs is not None:
            grad_flows = warp_splat_backward_interleaved(pairs, *state)
        else:
            grad_flows = warp_splat_backward(grad_iwe, grad_iwt, *state)
    return None, None, None, None, None, grad_flows, None, None, None


warp_splat.register_autograd(_backward, setup_context=_setup_context)


@torch.library.custom_op("evdepth::cm_loss", mutates_args=())
def cm_loss(iwe: Tensor, iwt: Tensor, eps: float) -> tuple[Tensor, Tensor]:
    """The CM loss per reference of docs/design.md §4 (the compiled ``cm_loss_cpu.h``, CPU tensors):
    ``(loss, count)``, both (B, T+1); ``count`` (active pixels + eps) is saved for the backward."""
    loss, count = loader.cpu_extension().cm_loss_forward(iwe.contiguous(), iwt.contiguous(), eps)
    return loss, count


@cm_loss.register_fake
def _cm_loss_fake(iwe, iwt, eps):
    per_reference = iwe.shape[:1] + iwe.shape[2:3]
    return iwe.new_empty(per_reference), iwe.new_empty(per_reference)


@torch.library.custom_op("evdepth::cm_loss_backward", mutates_args=())
def cm_loss_backward(grad: Tensor, iwe: Tensor, iwt: Tensor, count: Tensor, eps: float) -> Tensor:
    """d loss / d iwe and d loss / d iwt interleaved per pixel, (B, 2, T+1, H, W, 2) with ``[..., 0]`` =
    d loss / d iwe (one tensor: a custom op may not return outputs that alias each other)."""
    saved = (grad, iwe, iwt, count)
    return loader.cpu_extension().cm_loss_backward(*[t.contiguous() for t in saved], eps)


@cm_loss_backward.register_fake
def _cm_loss_backward_fake(grad, iwe, iwt, count, eps):
    return iwe.new_empty((*iwe.shape, 2))


def _loss_setup_context(ctx, inputs, output) -> None:
    iwe, iwt, eps = inputs
    ctx.save_for_backward(iwe, iwt, output[1])
    ctx.eps = eps
    ctx.mark_non_differentiable(output[1])


def _loss_backward(ctx, grad_loss, grad_count):
    iwe, iwt, count = ctx.saved_tensors
    pairs = cm_loss_backward(grad_loss, iwe, iwt, count, ctx.eps)
    # The two halves, views of one storage: warp_splat's backward reads them in place (_interleaved_pairs).
    return pairs[..., 0], pairs[..., 1], None


cm_loss.register_autograd(_loss_backward, setup_context=_loss_setup_context)
