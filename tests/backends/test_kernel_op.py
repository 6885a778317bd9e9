"""The kernel backend's custom op: float32 accuracy, analytic gradients, op registration, determinism, errors.

Agreement with the oracle and the reference vectors (float64, 1e-9) is covered for every backend, the kernel
included, by the shared tests of this folder; these tests cover what is specific to the compiled op.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from evdepth.backends.kernel import KernelBackend, KernelToolchainMissing, cpu_extension
from evdepth.backends.kernel import ops as kernel_ops
from evdepth.bench.synthetic_inputs import synthetic_cm_inputs
from evdepth.errors import EvdepthInputError
from evdepth.loss import cm_loss, cm_loss_per_reference

VECTORS = Path(__file__).resolve().parents[2] / ".." / "shared" / "vectors" / "cm_reference.npz"


@pytest.fixture(scope="module")
def kernel() -> KernelBackend:
    """The kernel backend with its CPU op built (once per session; the build is cached on disk). Skipped only
    where no toolchain exists; a build that fails (a bug in the sources) fails the tests."""
    try:
        cpu_extension()
    except KernelToolchainMissing as exc:
        pytest.skip(f"the kernel CPU op cannot be built here: {exc}")
    return KernelBackend()


def interior_case(
    seed: int,
    n: int = 12,
    num_windows: int = 2,
    num_bins: int = 3,
    height: int = 9,
    width: int = 11,
    flow_scale: float = 0.3,
    dtype: torch.dtype = torch.float64,
):
    """Events well inside the image and small smooth flows, so that no event changes mask or bilinear cell
    under a finite-difference perturbation (x, y start at cell centres +- 0.2)."""
    g = torch.Generator().manual_seed(seed)
    cells = torch.stack(
        [torch.randint(2, width - 3, (n,), generator=g), torch.randint(2, height - 3, (n,), generator=g)], 1
    )
    xy = cells.to(dtype) + 0.3 + 0.4 * torch.rand(n, 2, generator=g, dtype=dtype)
    bin = torch.randint(0, num_bins, (n,), generator=g)
    z = bin.to(dtype) + 0.1 + 0.8 * torch.rand(n, generator=g, dtype=dtype)
    p = torch.where(torch.rand(n, generator=g) < 0.5, -1.0, 1.0).to(dtype)
    batch = torch.randint(0, num_windows, (n,), generator=g)
    flows = flow_scale * torch.randn(num_windows, num_bins, 2, height, width, generator=g, dtype=dtype)
    return xy, z, bin, p, batch, flows


def dense_case(
    seed: int,
    per_bin: int,
    num_windows: int = 2,
    num_bins: int = 4,
    size: int = 48,
    dtype: torch.dtype = torch.float64,
):
    """Many events (some leaving the image) over a smooth expanding flow, bins and windows interleaved."""
    g = torch.Generator().manual_seed(seed)
    n = per_bin * num_bins * num_windows
    xy = (size - 1) * torch.rand(n, 2, generator=g, dtype=dtype)
    bin = torch.randint(0, num_bins, (n,), generator=g)
    z = bin.to(dtype) + torch.rand(n, generator=g, dtype=dtype)
    p = torch.where(torch.rand(n, generator=g) < 0.5, -1.0, 1.0).to(dtype)
    batch = torch.randint(0, num_windows, (n,), generator=g)
    grid = torch.linspace(-1.5, 1.5, size, dtype=dtype)
    field = torch.stack(torch.meshgrid(grid, grid, indexing="xy"))  # (2, H, W): u grows with x, v with y
    flows = field.expand(num_windows, num_bins, 2, size, size).contiguous()
    flows = flows + 0.2 * torch.randn(flows.shape, generator=g, dtype=dtype)
    return xy, z, bin, p, batch, flows


def loss_and_grad(backend, xy, z, bin, p, batch, flows, base):
    flows = flows.detach().clone().requires_grad_(True)
    iwe, iwt = backend.warp_splat(xy, z, bin, p, batch, flows, base)
    loss = cm_loss(iwe, iwt, backend=backend)  # the kernel backend's compiled loss
    loss.backward()
    return iwe.detach(), iwt.detach(), loss.detach(), flows.grad


def relative_error(actual: torch.Tensor, expected: torch.Tensor) -> float:
    return float((actual.double() - expected).abs().max() / expected.abs().max().clamp_min(1e-300))


@pytest.mark.parametrize("case", [0, 1, 2, 3])
def test_float32_agrees_with_float64_on_reference_cases(kernel, case):
    """float32 arithmetic against float64 arithmetic on the same (float32-representable) inputs, so that
    only the op's rounding is measured, not that of the inputs; the float64 run must match the vectors."""
    if not VECTORS.is_file():
        pytest.skip(f"reference vectors not found at {VECTORS.resolve()}")
    with np.load(VECTORS) as data:
        get = lambda key: torch.from_numpy(data[f"case{case}_{key}"])  # noqa: E731
        base = int(data[f"case{case}_base"])
        args = [get(k) for k in ("xy", "z", "bin", "p", "batch", "flows")]
        expected = [get(k) for k in ("iwe", "iwt", "loss", "grad_flows")]
    got64 = loss_and_grad(kernel, *args, base)
    for actual, want in zip(got64, expected, strict=True):
        assert relative_error(actual, want) < 1e-9
    args32 = [t.float() if t.is_floating_point() else t for t in args]
    got32 = loss_and_grad(kernel, *args32, base)
    rounded64 = loss_and_grad(kernel, *[t.double() if t.is_floating_point() else t for t in args32], base)
    assert got32[0].dtype == torch.float32 and got32[3].dtype == torch.float32
    # The loss gradient d avg^2 / d iwe = -2 iwt^2 / iwe^3 amplifies the rounding of the tiny corner weights
    # of these cases' border events (up to ~2e-4 relative in the flow gradient); images and loss stay at 1e-4.
    for actual, want, tolerance in zip(got32, rounded64, (1e-4, 1e-4, 1e-4, 1e-3), strict=True):
        assert relative_error(actual, want) < tolerance


@pytest.mark.parametrize(("motion", "base"), [("iterative", 1), ("iterative", 3), ("linear", 2)])
def test_gradcheck_float64(kernel, motion, base):
    """Full (not fast-mode) finite-difference Jacobian of (iwe, iwt) w.r.t. every flow value."""
    xy, z, bin, p, batch, flows = interior_case(seed=base, n=8, num_bins=3, height=7, width=8)
    linear = motion == "linear"

    def images(f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        iwe, iwt, *_ = kernel_ops.warp_splat(xy, z, bin, p, batch, f, base, 64, linear)
        return iwe, iwt

    assert torch.autograd.gradcheck(images, (flows.requires_grad_(True),), eps=1e-6, atol=1e-7, rtol=1e-5)


def test_gradient_reaches_every_step_of_the_chain(kernel):
    """A perturbation of the first flow map moves the positions at the far references: their splat gradient
    must reach map 0 through the Jacobian of every later step (not just the direct sample)."""
    xy, z, bin, p, batch, flows = interior_case(seed=7, n=1, num_windows=1, num_bins=4, height=15, width=15)
    bin[:] = 0
    z[:] = 0.5
    flows = flows.requires_grad_(True)
    iwe, _ = kernel.warp_splat(xy, z, bin, p, batch, flows, 4)
    weights = torch.zeros_like(iwe)
    weights[:, :, 4] = torch.randn(weights[:, :, 4].shape, dtype=weights.dtype)  # only the last reference
    (grad,) = torch.autograd.grad((iwe * weights).sum(), flows)
    assert grad[0, 0].abs().sum() > 0 and grad[0, 3].abs().sum() > 0


def test_opcheck(kernel):
    xy, z, bin, p, batch, flows = interior_case(seed=3)
    flows.requires_grad_(True)
    for linear in (False, True):
        args = (xy, z, bin, p, batch, flows, 2, 64, linear)
        torch.library.opcheck(torch.ops.evdepth.warp_splat.default, args)
        fixed = flows.detach()
        iwe, iwt, *state = torch.ops.evdepth.warp_splat(xy, z, bin, p, batch, fixed, 2, 64, linear)
        grads = (torch.randn_like(iwe), torch.randn_like(iwt))
        torch.library.opcheck(
            torch.ops.evdepth.warp_splat_backward.default,
            (*grads, xy, z, bin, p, batch, fixed, *state, 2, 64, linear),
        )
        pairs = torch.stack(grads, -1)  # the interleaved layout of the compiled loss's gradients
        torch.library.opcheck(
            torch.ops.evdepth.warp_splat_backward.default,
            (pairs[..., 0], pairs[..., 1], xy, z, bin, p, batch, fixed, *state, 2, 64, linear),
        )


def test_saved_positions_and_mask(kernel):
    """Zero flow: every inside event sits at its own position at every reference; outside ones are masked.
    The CPU op saves, per reference, a row of x then a row of y of its events sorted by (bin, row band), with
    zeros for masked events and unused slots (cm_cpu.cpp)."""
    xy = torch.tensor([[2.25, 4.5], [7.9, 1.0], [8.0, 2.0], [-0.1, 2.0], [3.5, 0.5]], dtype=torch.float64)
    z = torch.tensor([0.5, 1.25, 1.5, 0.0, 0.75], dtype=torch.float64)
    bin = torch.tensor([0, 1, 1, 0, 0])
    p = torch.tensor([1.0, -1.0, 1.0, 1.0, 1.0], dtype=torch.float64)
    batch = torch.tensor([0, 0, 0, 0, 0])
    flows = torch.zeros(1, 2, 2, 6, 9, dtype=torch.float64)
    iwe, iwt, positions, valid, order = kernel_ops.warp_splat(xy, z, bin, p, batch, flows, 2, 16, False)
    assert valid.tolist() == [True, True, False, False, True]  # x = W - 1 = 8 and x < 0 are outside
    # The sort the backward reuses (SortState, int32 words, each part padded to 16 words): sorted events
    # (unselected ones last, in input order), then the offsets of bins 0, 1 and the end of the selected
    # events; from word 16 on the sorted events' x, y, z (float64: 16 words each), plane and mask (16 each).
    assert order.dtype == torch.int32 and order.shape == (96,)
    assert order[:8].tolist() == [4, 0, 1, 2, 3, 0, 2, 3]
    assert positions.shape == (3, 5, 2)
    rows = positions.reshape(3, 2, 5)  # [r][x row, y row][sorted slot]
    # Sorted: bin 0 by row band of 4 rows (event 4 in rows 0-3, then event 0 in rows 4-7), then bin 1
    # (event 1; events 2 and 3 start outside the image: no slot), then two unused slots.
    expected_x = torch.tensor([3.5, 2.25, 7.9, 0.0, 0.0], dtype=torch.float64)
    expected_y = torch.tensor([0.5, 4.5, 1.0, 0.0, 0.0], dtype=torch.float64)
    assert torch.equal(rows[:, 0], expected_x.expand(3, 5))
    assert torch.equal(rows[:, 1], expected_y.expand(3, 5))
    assert torch.equal(order[16:32].view(torch.float64)[:5], expected_x)
    assert torch.equal(order[32:48].view(torch.float64)[:5], expected_y)
    assert order[48:64].view(torch.float64)[:5].tolist() == [0.75, 0.5, 1.25, 0.0, 0.0]
    assert order[64:69].tolist() == [1, 1, 0, 0, 0]  # plane = batch * 2 + (p > 0)
    assert order[80:96].view(torch.uint8)[:5].tolist() == [1, 1, 1, 0, 0]  # the mask, sorted
    assert float(iwe.sum()) == pytest.approx(3 * 3)  # three live events at three references (T = 2, base 2)


def test_sort_by_row_band_keeps_results(kernel):
    """The op's processing order (bin, then band of image rows) is internal: shuffling the input events only
    changes the summation order, and reversing it gives the same images and gradient to rounding."""
    case = dense_case(seed=4, per_bin=400)
    order = torch.randperm(case[0].shape[0], generator=torch.Generator().manual_seed(0))
    shuffled = [t[order].contiguous() for t in case[:5]] + [case[5]]
    first = loss_and_grad(kernel, *case, 3)
    second = loss_and_grad(kernel, *shuffled, 3)
    for a, b in zip(first, second, strict=True):
        assert relative_error(a, b) < 1e-12


def test_bit_identical_across_runs_threads_and_grain(kernel):
    case = dense_case(seed=11, per_bin=3000)
    threads = torch.get_num_threads()
    results = []
    try:
        for num_threads, grain in ((1, 4096), (2, 4096), (2, 500), (1, 100000), (2, 4096)):
            torch.set_num_threads(num_threads)
            results.append(loss_and_grad(KernelBackend(grain=grain), *case, 3))
    finally:
        torch.set_num_threads(threads)
    first = results[0]
    assert first[0].sum() > 0 and first[3].abs().sum() > 0
    for other in results[1:]:
        for a, b in zip(first, other, strict=True):
            assert torch.equal(a, b)


def test_float32_agrees_with_float64_dense(kernel):
    """Images and the gradient of a fixed linear functional of them (the op's own backward, without the
    loss's conditioning) in float32 against float64 on the same inputs."""
    case32 = [t.float() if t.is_floating_point() else t for t in dense_case(seed=5, per_bin=500)]
    case64 = [t.double() if t.is_floating_point() else t for t in case32]
    results = []
    for case in (case32, case64):
        flows = case[5].clone().requires_grad_(True)
        iwe, iwt = kernel.warp_splat(*case[:5], flows, 2)
        g = torch.Generator().manual_seed(0)
        w_e, w_t = (torch.randn(iwe.shape, generator=g, dtype=torch.float64).to(iwe.dtype) for _ in range(2))
        ((iwe * w_e).sum() + (iwt * w_t).sum()).backward()
        results.append((iwe.detach(), iwt.detach(), flows.grad))
    for a, b in zip(*results, strict=True):
        assert a.dtype == torch.float32 and b.dtype == torch.float64
        assert relative_error(a, b) < 1e-4


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_one_pass_value_check_flags_each_bad_value(kernel, dtype):
    """``events_valid`` (the kernel backend's replacement of the shared per-event checks) accepts valid events
    and rejects each kind of bad value on its own, including NaN and infinities and z at the bin edges."""
    xy, z, bin, p, batch, flows = (t.to(dtype) if t.is_floating_point() else t for t in interior_case(seed=2))
    check = lambda *a: cpu_extension().events_valid(*a, flows.shape[0], flows.shape[1], 4)  # noqa: E731
    assert check(xy, z, bin, p, batch)
    edge = z.clone()
    edge[0], edge[1] = float(bin[0]), float(bin[1] + 1)  # both ends of [bin, bin + 1] are valid
    assert check(xy, edge, bin, p, batch)
    bad = {
        "xy": (xy, 3, float("inf")),
        "z": (z, 4, float("nan")),
        "p": (p, 2, 0.0),
        "bin": (bin, 7, -1),
        "batch": (batch, 9, flows.shape[0]),
    }
    for name, (tensor, index, value) in bad.items():
        changed = tensor.clone()
        changed.view(-1)[index] = value
        args = {"xy": xy, "z": z, "bin": bin, "p": p, "batch": batch, name: changed}
        assert not check(args["xy"], args["z"], args["bin"], args["p"], args["batch"]), name
    late = z.clone()
    late[6] = float(bin[6]) + 1.5
    assert not check(xy, late, bin, p, batch)


def test_no_events_gives_zero_images_and_gradient(kernel):
    flows = torch.randn(1, 3, 2, 5, 6, dtype=torch.float64, requires_grad=True)
    empty = torch.zeros(0, dtype=torch.float64)
    no_index = torch.zeros(0, dtype=torch.int64)
    no_xy = torch.zeros(0, 2, dtype=torch.float64)
    iwe, iwt = kernel.warp_splat(no_xy, empty, no_index, empty, no_index, flows, 2)
    assert iwe.shape == (1, 2, 4, 5, 6) and not iwe.any() and not iwt.any()
    (iwe.sum() + iwt.sum()).backward()
    assert flows.grad is not None and not flows.grad.any()


def test_bad_inputs_raise_clear_errors(kernel):
    xy, z, bin, p, batch, flows = interior_case(seed=1)
    with pytest.raises(EvdepthInputError, match="flows.*float32 or float64"):
        kernel.warp_splat(xy.half(), z.half(), bin, p.half(), batch, flows.half(), 2)
    bad_bin = bin.clone()
    bad_bin[0] = 3
    with pytest.raises(EvdepthInputError, match="bin"):
        kernel.warp_splat(xy, z, bad_bin, p, batch, flows, 2)
    with pytest.raises(EvdepthInputError, match="base"):
        kernel.warp_splat(xy, z, bin, p, batch, flows, 0)
    with pytest.raises(EvdepthInputError, match="motion"):
        KernelBackend("quadratic")
    with pytest.raises(EvdepthInputError, match="grain"):
        KernelBackend(grain=0)
    # The kernel's one-pass value check defers to the shared validation for the message.
    bad_z = z.clone()
    bad_z[5] = float("nan")
    with pytest.raises(EvdepthInputError, match=r"z\[5\] = nan"):
        kernel.warp_splat(xy, bad_z, bin, p, batch, flows, 2)
    # The op itself (called directly, without the backend's validation) still refuses out-of-range indices.
    with pytest.raises(RuntimeError, match="bin index outside"):
        torch.ops.evdepth.warp_splat(xy, z, bad_bin, p, batch, flows, 2, 64, False)
    bad_batch = batch.clone()
    bad_batch[-1] = -1
    with pytest.raises(RuntimeError, match="batch index outside"):
        torch.ops.evdepth.warp_splat(xy, z, bin, p, bad_batch, flows, 2, 64, False)


def test_backward_refuses_an_order_that_is_not_the_forwards(kernel):
    """The backward reuses the forward's sort (`order`, with the compact event arrays); an order from
    elsewhere is refused before any indexing (bin offsets or image planes out of range, or the wrong length),
    not read out of bounds."""
    xy, z, bin, p, batch, flows = interior_case(seed=5, dtype=torch.float32)
    iwe, iwt, positions, valid, order = kernel_ops.warp_splat(xy, z, bin, p, batch, flows, 2, 64, False)
    grads = (torch.ones_like(iwe), torch.ones_like(iwt))
    n = xy.shape[0]

    def backward(o):
        op = torch.ops.evdepth.warp_splat_backward
        return op(*grads, xy, z, bin, p, batch, flows, positions, valid, o, 2, 64, False)

    assert torch.isfinite(backward(order)).all()

    def padded(words: int) -> int:
        return -(-words // 16) * 16

    plane = padded(n + flows.shape[1] + 1) + 3 * padded(n)  # float32: one word per scalar
    bad_plane = order.clone()
    bad_plane[plane] = 2 * flows.shape[0]  # batch B: outside the images
    with pytest.raises(RuntimeError, match="not the forward's sort"):
        backward(bad_plane)
    bad_offsets = order.clone()
    bad_offsets[n + 1] = n + 1
    with pytest.raises(RuntimeError, match=r"not the forward's sort .*\(bin offsets\)"):
        backward(bad_offsets)
    with pytest.raises(RuntimeError, match=r"int32 \(" + str(order.numel()) + r",\)"):
        backward(order[:-1])


def random_images(seed: int, shape: tuple[int, ...], dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
    """iwe, iwt with about 30 % empty pixels and iwt <= iwe (as splatted weights are)."""
    g = torch.Generator().manual_seed(seed)
    iwe = 3 * torch.rand(shape, generator=g, dtype=dtype) * (torch.rand(shape, generator=g) > 0.3)
    return iwe, iwe * torch.rand(shape, generator=g, dtype=dtype)


@pytest.mark.parametrize(("dtype", "rtol"), [(torch.float32, 1e-6), (torch.float64, 1e-13)])
def test_compiled_cm_loss_matches_the_shared_loss(kernel, dtype, rtol):
    """The compiled loss (one pass per direction) against the shared Python loss of loss/cm.py: values up to
    the summation order, gradients bit for bit (the backward is the same arithmetic), on two windows and an
    image size that is not a multiple of the 16 summation lanes."""
    iwe, iwt = random_images(1, (2, 2, 5, 13, 17), dtype)
    weights = torch.rand(2, 5, generator=torch.Generator().manual_seed(2), dtype=dtype)
    results = []
    for backend in (None, kernel):
        inputs = [iwe.clone().requires_grad_(True), iwt.clone().requires_grad_(True)]
        per_reference = cm_loss_per_reference(*inputs, backend=backend)
        (per_reference * weights).sum().backward()
        results.append((per_reference.detach(), inputs[0].grad, inputs[1].grad))
    (shared, *shared_grads), (compiled, *compiled_grads) = results
    assert compiled.dtype == dtype and compiled.shape == (2, 5)
    assert torch.allclose(compiled, shared, rtol=rtol, atol=0)
    for a, b in zip(compiled_grads, shared_grads, strict=True):
        assert torch.equal(a, b)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_images_and_gradients_stay_interleaved_from_op_to_loss_and_back(kernel, monkeypatch, dtype):
    """In a real autograd step with the kernel backend's own loss, the op's images are the two halves of one
    interleaved tensor, the loss reads them so, and the op's backward reads the loss's two gradients in
    place, interleaved per pixel (the very tensor the loss's backward wrote: no copy); d loss / d flows is
    bit for bit the one from the shared loss's planar gradients."""
    calls: dict[str, list] = {"loss": [], "backward": []}

    def spy(name, attribute):
        function = getattr(kernel_ops, attribute)

        def call(*args):
            result = function(*args)
            calls[name].append(result if name == "loss" else args[:2])
            return result

        monkeypatch.setattr(kernel_ops, attribute, call)

    spy("loss", "_loss_backward")
    spy("backward", "_backward")
    inputs = synthetic_cm_inputs(300, batch_size=2, num_bins=4, height=24, width=30, dtype=dtype)
    xy, z, bin, p, batch, flows = [t.detach() for t in inputs.args()]
    grads = []
    for loss_backend in (kernel, None):
        leaf = flows.clone().requires_grad_(True)
        iwe, iwt = kernel.warp_splat(xy, z, bin, p, batch, leaf, inputs.base)
        assert kernel_ops._is_interleaved_pair(iwe, iwt)
        cm_loss(iwe, iwt, backend=loss_backend).backward()
        grads.append(leaf.grad)
    assert len(calls["loss"]) == 1 and len(calls["backward"]) == 2
    (own_iwe, own_iwt), (shared_iwe, shared_iwt) = calls["backward"]
    assert kernel_ops._is_interleaved_pair(own_iwe, own_iwt)
    assert own_iwe.data_ptr() == calls["loss"][0].data_ptr()
    assert not kernel_ops._is_interleaved_pair(shared_iwe, shared_iwt)
    assert grads[0].abs().sum() > 0 and torch.equal(grads[0], grads[1])


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_compiled_loss_reads_planar_and_interleaved_images_alike(kernel, dtype):
    """The compiled loss and its gradients are the same bit for bit from the op's interleaved images and from
    planar copies of them; a pair in neither layout is copied into the planar one."""
    inputs = synthetic_cm_inputs(300, batch_size=2, num_bins=3, height=20, width=26, dtype=dtype)
    iwe, iwt = kernel.warp_splat(*[t.detach() for t in inputs.args()], inputs.base)
    layouts = {
        "interleaved": (iwe, iwt),
        "planar": (iwe.contiguous(), iwt.contiguous()),
        "transposed": (iwe.transpose(3, 4).contiguous().transpose(3, 4), iwt),
    }
    results = {}
    for name, (e, t) in layouts.items():
        leaves = [e.detach().requires_grad_(True), t.detach().requires_grad_(True)]
        if name != "transposed":  # detach keeps the strides, and so the layout
            assert kernel_ops._is_interleaved_pair(*leaves) == (name == "interleaved")
        loss = kernel_ops.cm_loss(*leaves, 1e-9)[0]
        (loss * torch.arange(1.0, loss.numel() + 1, dtype=dtype).reshape(loss.shape)).sum().backward()
        results[name] = (loss.detach(), leaves[0].grad, leaves[1].grad)
    for name in ("planar", "transposed"):
        for a, b in zip(results["interleaved"], results[name], strict=True):
            assert torch.equal(a, b)


def _op_step(warp_splat, cm_loss_op, flows, args, linear):
    """Images, loss and d loss / d flows of one step through the given entry points of the op and loss."""
    leaf = flows.clone().requires_grad_(True)
    iwe, iwt, *_ = warp_splat(*args, leaf, 2, 64, linear)
    loss = cm_loss_op(iwe, iwt, 1e-9, True)[0]
    loss.backward()
    return iwe.detach(), iwt.detach(), loss.detach(), leaf.grad


@pytest.mark.parametrize("linear", [False, True])
def test_eager_functions_and_custom_ops_agree_bit_for_bit(kernel, linear):
    """The eager entry points (autograd Functions calling the extension) and the registered custom ops
    (what torch.compile traces) give the same images, loss and flow gradient, bit for bit."""
    xy, z, bin, p, batch, flows = dense_case(seed=5, per_bin=40, dtype=torch.float32)
    args = (xy, z, bin, p, batch)
    eager = _op_step(kernel_ops.warp_splat, kernel_ops.cm_loss, flows, args, linear)
    registered = _op_step(torch.ops.evdepth.warp_splat, torch.ops.evdepth.cm_loss, flows, args, linear)
    assert eager[3].abs().sum() > 0
    for a, b in zip(eager, registered, strict=True):
        assert torch.equal(a, b)


# The validation's host-side checks (the compiled value check, the loader's file checks) break the graph.
@pytest.mark.filterwarnings("ignore:Dynamo does not know how to trace", "ignore:Dynamo detected a call to a")
def test_torch_compile_traces_the_custom_ops(kernel):
    """Under torch.compile the backend's warp_splat and its own loss run through the registered custom ops
    (traced with their fake kernels) and give the eager step's loss and flow gradient."""
    traced: list[str] = []

    def recording_backend(graph: torch.fx.GraphModule, example_inputs):
        traced.extend(str(node.target) for node in graph.graph.nodes if node.op == "call_function")
        return torch._dynamo.lookup_backend("aot_eager")(graph, example_inputs)

    inputs = synthetic_cm_inputs(50, batch_size=1, num_bins=3, height=12, width=14)
    xy, z, bin, p, batch, flows = [t.detach() for t in inputs.args()]

    def step(f: torch.Tensor) -> torch.Tensor:
        iwe, iwt = kernel.warp_splat(xy, z, bin, p, batch, f, inputs.base)
        return cm_loss(iwe, iwt, backend=kernel)

    results = []
    for fn in (step, torch.compile(step, backend=recording_backend)):
        leaf = flows.clone().requires_grad_(True)
        loss = fn(leaf)
        loss.backward()
        results.append((loss.detach(), leaf.grad))
    (eager_loss, eager_grad), (compiled_loss, compiled_grad) = results
    assert "evdepth.warp_splat" in " ".join(traced) and "evdepth.cm_loss" in " ".join(traced)
    assert eager_grad.abs().sum() > 0
    assert torch.equal(compiled_loss, eager_loss) and torch.equal(compiled_grad, eager_grad)


def test_compiled_cm_loss_gradcheck_and_opcheck(kernel):
    iwe, iwt = random_images(3, (2, 2, 3, 5, 7), torch.float64)
    shifted = [(iwe + 0.5).requires_grad_(True), iwt.clone().requires_grad_(True)]  # away from the kinks
    for mean in (False, True):
        assert torch.autograd.gradcheck(lambda e, t, m=mean: kernel_ops.cm_loss(e, t, 1e-9, m)[0], shifted)
        args = (iwe.float(), iwt.float(), 1e-9, mean)
        assert set(torch.library.opcheck(torch.ops.evdepth.cm_loss.default, args).values()) == {"SUCCESS"}


def test_compiled_cm_loss_of_empty_images_is_zero(kernel):
    iwe = torch.zeros(1, 2, 3, 4, 5, requires_grad=True)
    iwt = torch.zeros(1, 2, 3, 4, 5, requires_grad=True)
    loss = cm_loss(iwe, iwt, backend=kernel)
    loss.backward()
    assert float(loss.detach()) == 0.0 and torch.equal(iwe.grad, torch.zeros_like(iwe))
    assert torch.equal(iwt.grad, torch.zeros_like(iwt))


def test_kernel_backend_leaves_other_dtypes_to_the_shared_loss(kernel):
    iwe, iwt = random_images(4, (1, 2, 3, 4, 5), torch.float64)
    assert kernel.own_cm_loss(iwe.half(), iwt.half(), 1e-9) is None
    assert kernel.own_cm_loss(iwe, iwt.float(), 1e-9) is None  # mixed dtypes: the shared loss's error
    assert torch.allclose(cm_loss(iwe, iwt, backend=kernel), cm_loss(iwe, iwt), rtol=1e-13, atol=0)
