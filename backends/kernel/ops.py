"""The compiled op ``warp_splat``, the compiled CM loss ``cm_loss`` and their backwards (docs/design.md
§3, §4), as torch custom ops (``torch.ops.evdepth.*``) and as eager autograd Functions.

``warp_splat(xy, z, bin, p, batch, flows, base, grain, linear) -> (iwe, iwt, positions, valid, order)``:

- inputs as in docs/design.md §3 (``xy`` (N, 2), ``z``/``p`` (N,) of flows' dtype, ``bin``/``batch`` (N,)
  int64, ``flows`` (B, T, 2, H, W) float32/float64 in px/bin), ``base`` >= 1, ``grain`` the fewest events per
  CPU task (it does not change the results, which are bit-identical for any grain and thread count),
  ``linear`` the motion model (False: iterative, True: linear);
- outputs ``iwe``, ``iwt`` (B, 2, T+1, H, W), differentiable w.r.t. ``flows``; ``positions`` ((T+1) * N * 2
  values, shape (T+1, N, 2)), ``valid`` (N,) bool (False: masked or starting outside) and ``order`` (int32)
  are saved for the analytic backward and are not differentiable. The CPU op's ``iwe`` and ``iwt`` are the two
  halves ``[..., 0]``, ``[..., 1]`` of one (B, 2, T+1, H, W, 2) tensor, the layout its splat accumulates in
  (no copy into two planes; NOTES.md, step 37); the CUDA op's are two contiguous tensors. ``positions`` and
  ``order`` are each device op's own state for its backward: the CUDA op stores event n's (x, y) at reference
  r in ``positions[r, n]`` (zero for masked events) and needs no order (its ``order`` is empty, taken back and
  ignored by its backward); the CPU op stores, per reference, a row of x and a row of y of its events in its
  processing order, and in ``order`` (int32, :func:`_cpu_sort_words` values) that order — the events sorted
  by bin and row band, then the bin offsets — followed by the sorted events' compact arrays and mask, so that
  its backward neither sorts nor gathers again (``SortState`` in ``cm_cpu.cpp``).

``cm_loss(iwe, iwt, eps, mean) -> (loss, count)``: the CM loss per reference (docs/design.md §4) on those
images (or its mean), in one compiled pass forward and one backward (CPU only; the kernel backend's
``own_cm_loss``), differentiable w.r.t. ``iwe`` and ``iwt`` (first order). It reads the CPU op's interleaved
images in place; its backward writes both gradients interleaved the same way, one (B, 2, T+1, H, W, 2) tensor
whose two halves it passes on, and ``warp_splat``'s backward reads them in place too (the CPU adjoint reads a
cell row of both with one load; NOTES.md, step 35). Any other pair of images or gradients is made contiguous
and read planar.

The implementation runs the C++ op for CPU tensors and the CUDA op for CUDA tensors, both through the same
interface (five outputs forward, ``order`` passed back to the backward); each is compiled on first use (see
:mod:`evdepth.backends.kernel.loader`). :func:`warp_splat` and :func:`cm_loss` are the entry points: in eager
mode plain autograd Functions that call the extension directly (the custom ops' dispatch adds a cost to
every call; measured in NOTES.md, step 36), and while ``torch.compile`` traces, the registered custom ops,
whose fake kernels give the output shapes; both paths run the same implementations and autograd formulas,
so they agree bit for bit. The custom ops pass ``torch.library.opcheck``.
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


# The implementations: each calls the device's compiled extension. Both entry paths (the eager autograd
# Functions and the registered custom ops, below) run these, so their results are the same bit for bit.


def _forward(xy, z, bin, p, batch, flows, base, grain, linear) -> tuple[Tensor, ...]:
    """``(iwe, iwt, positions, valid, order)`` of the compiled op (module docstring)."""
    args = [t.contiguous() for t in (xy, z, bin, p, batch, flows)]
    return tuple(_extension(flows).forward(*args, base, grain, linear))


def _backward(grad_iwe, grad_iwt, xy, z, bin, p, batch, flows, positions, valid, order, base, grain, linear):
    """d loss / d flows (B, T, 2, H, W) from d loss / d iwe and d loss / d iwt (B, 2, T+1, H, W), read in
    place where they are an interleaved pair (:func:`_kernel_images`), else made contiguous."""
    grad_iwe, grad_iwt = _kernel_images(grad_iwe, grad_iwt)
    saved = [t.contiguous() for t in (xy, z, bin, p, batch, flows, positions, valid, order)]
    return _extension(flows).backward(grad_iwe, grad_iwt, *saved, base, grain, linear)


def _loss_forward(iwe: Tensor, iwt: Tensor, eps: float, mean: bool) -> tuple[Tensor, Tensor]:
    """``(loss, count)`` of the compiled CM loss (CPU): the loss per reference (B, T+1), or with ``mean`` its
    mean (0-dim), and the active-pixel count + eps (B, T+1)."""
    loss, count = loader.cpu_extension().cm_loss_forward(*_kernel_images(iwe, iwt), eps, mean)
    return loss, count


def _loss_backward(grad: Tensor, iwe: Tensor, iwt: Tensor, count: Tensor, eps: float) -> Tensor:
    """d loss / d iwe and d loss / d iwt interleaved per pixel, (B, 2, T+1, H, W, 2), ``[..., 0]``: d/d iwe,
    from the gradient of the loss per reference (B, T+1) or of its mean (0-dim)."""
    return loader.cpu_extension().cm_loss_backward(grad, *_kernel_images(iwe, iwt), count, eps)


def _is_interleaved_pair(a: Tensor, b: Tensor) -> bool:
    """Whether ``a`` and ``b`` are the halves ``[..., 0]`` and ``[..., 1]`` of one contiguous (..., 2) CPU
    tensor, as the CPU op's images and the compiled loss's gradients are (the C++ loops read them so)."""
    if a.device.type != "cpu" or b.device.type != "cpu" or a.shape != b.shape or a.dtype != b.dtype:
        return False
    halves = [2] * a.dim()
    for k in range(a.dim() - 2, -1, -1):
        halves[k] = halves[k + 1] * a.shape[k + 1]
    same_storage = a.untyped_storage().data_ptr() == b.untyped_storage().data_ptr()
    strided = list(a.stride()) == halves == list(b.stride())
    return same_storage and strided and b.storage_offset() == a.storage_offset() + 1


def _kernel_images(a: Tensor, b: Tensor) -> tuple[Tensor, Tensor]:
    """A pair of images or image gradients (B, 2, T+1, H, W) in a layout the C++ loops read: unchanged if
    interleaved (:func:`_is_interleaved_pair`), else both contiguous (a copy only where they are not)."""
    if _is_interleaved_pair(a, b):
        return a, b
    return a.contiguous(), b.contiguous()


# The autograd formulas, shared by both entry paths; `backward` is the call that computes d loss / d flows or
# d loss / d images (an implementation above, or the custom op that wraps it).


def _setup_context(ctx, inputs, output) -> None:
    xy, z, bin, p, batch, flows, base, grain, linear = inputs
    _, _, positions, valid, order = output
    ctx.save_for_backward(xy, z, bin, p, batch, flows, positions, valid, order)
    ctx.base, ctx.grain, ctx.linear = base, grain, linear
    ctx.mark_non_differentiable(positions, valid, order)
    # No zero-filled gradients for the non-differentiable outputs: positions alone is (T+1) * N * 2 values,
    # which autograd would otherwise fill with zeros at every backward (figures: NOTES.md, step 18).
    ctx.set_materialize_grads(False)


def _flow_gradient(ctx, grad_iwe, grad_iwt, backward) -> tuple:
    xy, z, bin, p, batch, flows, positions, valid, order = ctx.saved_tensors
    grad_flows = None
    if ctx.needs_input_grad[5]:
        image = (flows.shape[0], 2, flows.shape[1] + 1, flows.shape[3], flows.shape[4])
        if grad_iwe is None:
            grad_iwe = flows.new_zeros(image)
        if grad_iwt is None:
            grad_iwt = flows.new_zeros(image)
        state = (xy, z, bin, p, batch, flows, positions, valid, order, ctx.base, ctx.grain, ctx.linear)
        grad_flows = backward(grad_iwe, grad_iwt, *state)
    return None, None, None, None, None, grad_flows, None, None, None


def _loss_setup_context(ctx, inputs, output) -> None:
    iwe, iwt, eps, _ = inputs
    ctx.save_for_backward(iwe, iwt, output[1])
    ctx.eps = eps
    ctx.mark_non_differentiable(output[1])


def _loss_gradient(ctx, grad_loss, backward) -> tuple:
    iwe, iwt, count = ctx.saved_tensors
    pairs = backward(grad_loss, iwe, iwt, count, ctx.eps)
    # The two halves, views of one storage: warp_splat's backward reads them in place (_kernel_images).
    return pairs[..., 0], pairs[..., 1], None, None


# The eager path: plain autograd Functions that call the implementations directly. The custom ops cost
# more per call (two dispatcher round trips through Python, each boxing every argument), four calls per
# training step (measured in NOTES.md, step 36).


class _EagerWarpSplat(torch.autograd.Function):
    @staticmethod
    def forward(ctx, xy, z, bin, p, batch, flows, base, grain, linear):
        output = _forward(xy, z, bin, p, batch, flows, base, grain, linear)
        _setup_context(ctx, (xy, z, bin, p, batch, flows, base, grain, linear), output)
        return output

    @staticmethod
    def backward(ctx, grad_iwe, grad_iwt, grad_positions, grad_valid, grad_order):
        return _flow_gradient(ctx, grad_iwe, grad_iwt, _backward)


class _EagerCMLoss(torch.autograd.Function):
    @staticmethod
    def forward(ctx, iwe, iwt, eps, mean):
        output = _loss_forward(iwe, iwt, eps, mean)
        _loss_setup_context(ctx, (iwe, iwt, eps, mean), output)
        return output

    @staticmethod
    def backward(ctx, grad_loss, grad_count):
        return _loss_gradient(ctx, grad_loss, _loss_backward)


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
    """``evdepth::warp_splat`` (module docstring): the eager autograd Function, or, while ``torch.compile``
    traces, the registered custom op (whose fake kernel gives the shapes)."""
    if torch.compiler.is_compiling():
        return torch.ops.evdepth.warp_splat(xy, z, bin, p, batch, flows, base, grain, linear)
    return _EagerWarpSplat.apply(xy, z, bin, p, batch, flows, base, grain, linear)


def cm_loss(iwe: Tensor, iwt: Tensor, eps: float, mean: bool = False) -> tuple[Tensor, Tensor]:
    """``evdepth::cm_loss`` (module docstring): ``(loss, count)``, the loss per reference (B, T+1) or, with
    ``mean``, its mean over windows and references (0-dim; one op fewer in the graph than ``.mean()``, whose
    launch costs time between the op's passes over megabytes; NOTES.md, step 37), and the
    active-pixel count + eps (B, T+1). The eager autograd Function, or, while ``torch.compile`` traces, the
    registered custom op."""
    if torch.compiler.is_compiling():
        return torch.ops.evdepth.cm_loss(iwe, iwt, eps, mean)
    return _EagerCMLoss.apply(iwe, iwt, eps, mean)


# The registered custom ops: what torch.compile traces and torch.library.opcheck checks.


@torch.library.custom_op("evdepth::warp_splat", mutates_args=())
def _warp_splat_op(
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
    iwe, iwt, *state = _forward(xy, z, bin, p, batch, flows, base, grain, linear)
    # A custom op's outputs may not alias each other: the CPU op's two halves of one tensor are copied apart.
    return iwe.contiguous(), iwt.contiguous(), *state


def _cpu_sort_words(n, num_bins, itemsize):
    """The length of the CPU op's ``order`` (int32 words) for n events, T = ``num_bins`` and scalars of
    ``itemsize`` bytes: ``SortState::words()`` of ``cm_cpu.cpp`` (the indices, the bin offsets, then x, y, z,
    plane and the mask, each padded to 16 words); works on symbolic sizes too."""

    def padded(words):
        return (words + 15) // 16 * 16

    scalars = padded(n * (itemsize // 4))
    return padded(n + num_bins + 1) + 3 * scalars + padded(n) + padded((n + 3) // 4)


@_warp_splat_op.register_fake
def _warp_splat_fake(xy, z, bin, p, batch, flows, base, grain, linear):
    num_windows, num_bins, _, height, width = flows.shape
    image = (num_windows, 2, num_bins + 1, height, width)
    n = xy.shape[0]
    # The CPU op's sort (SortState); the CUDA op's is empty.
    order = (0,) if flows.device.type == "cuda" else (_cpu_sort_words(n, num_bins, flows.element_size()),)
    return (
        flows.new_empty(image),
        flows.new_empty(image),
        flows.new_empty((num_bins + 1, n, 2)),
        flows.new_empty((n,), dtype=torch.bool),
        flows.new_empty(order, dtype=torch.int32),
    )


@torch.library.custom_op("evdepth::warp_splat_backward", mutates_args=())
def _warp_splat_backward_op(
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
    return _backward(
        grad_iwe, grad_iwt, xy, z, bin, p, batch, flows, positions, valid, order, base, grain, linear
    )


@_warp_splat_backward_op.register_fake
def _warp_splat_backward_fake(
    grad_iwe, grad_iwt, xy, z, bin, p, batch, flows, positions, valid, order, base, grain, linear
):
    return flows.new_empty(flows.shape)


_warp_splat_op.register_autograd(
    lambda ctx, grad_iwe, grad_iwt, *_: _flow_gradient(ctx, grad_iwe, grad_iwt, _warp_splat_backward_op),
    setup_context=_setup_context,
)


@torch.library.custom_op("evdepth::cm_loss", mutates_args=())
def _cm_loss_op(iwe: Tensor, iwt: Tensor, eps: float, mean: bool) -> tuple[Tensor, Tensor]:
    """The CM loss of docs/design.md §4 (the compiled ``cm_loss_cpu.h``, CPU tensors): ``(loss, count)``,
    the loss per reference (B, T+1) or its mean (0-dim), and ``count`` (active pixels + eps, (B, T+1)),
    saved for the backward."""
    return _loss_forward(iwe, iwt, eps, mean)


@_cm_loss_op.register_fake
def _cm_loss_fake(iwe, iwt, eps, mean):
    per_reference = iwe.shape[:1] + iwe.shape[2:3]
    return iwe.new_empty(() if mean else per_reference), iwe.new_empty(per_reference)


@torch.library.custom_op("evdepth::cm_loss_backward", mutates_args=())
def _cm_loss_backward_op(grad: Tensor, iwe: Tensor, iwt: Tensor, count: Tensor, eps: float) -> Tensor:
    """d loss / d iwe and d loss / d iwt interleaved per pixel, (B, 2, T+1, H, W, 2) with ``[..., 0]`` =
    d loss / d iwe (one tensor: a custom op may not return outputs that alias each other)."""
    return _loss_backward(grad, iwe, iwt, count, eps)


@_cm_loss_backward_op.register_fake
def _cm_loss_backward_fake(grad, iwe, iwt, count, eps):
    return iwe.new_empty((*iwe.shape, 2))


_cm_loss_op.register_autograd(
    lambda ctx, grad_loss, grad_count: _loss_gradient(ctx, grad_loss, _cm_loss_backward_op),
    setup_context=_loss_setup_context,
)
