"""GPU check of the kernel backend's CUDA op, with nothing but PyTorch (and numpy) installed.

Builds the CUDA op (JIT, cached under the kernel cache), checks it against the C++ CPU op — forward iwe/iwt,
flow gradients of the CM loss and of a random linear functional, float64 and float32, both motion models —
runs a float64 ``torch.autograd.gradcheck`` of the CUDA op on a tiny case, and times forward and
forward+backward (CM loss included) with CUDA events (warm-up, then the median of the repeats) at 1k, 10k
and 100k events per bin (B = 1, T = 10, 128 x 128, base = T; the speed-study inputs of
:func:`evdepth.bench.synthetic_inputs.synthetic_cm_inputs`). The CPU op is timed on the same inputs for
comparison (``--cpu-repeats 0`` skips it). Timing and machine columns (CPU model, SIMD extension) come from
:mod:`evdepth.bench`.

    python jobs/gpu_check.py                      # CSV to $OUT/gpu_check.csv (or ./gpu_check.csv)
    python jobs/gpu_check.py --out check.csv --events-per-bin 1000 10000

Runs from a source checkout without an evdepth install (see ``import_from_checkout``). Exit status: 0 all
checks passed, 1 a check failed (the CSV is still written), 2 no CUDA device / no toolkit / build failed.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import torch  # noqa: E402
from checkout import import_from_checkout  # noqa: E402  (jobs/checkout.py)

CSV_FIELDS = (
    "device",
    "device_name",
    "dtype",
    "stage",
    "events_per_bin",
    "num_events",
    "batch_size",
    "num_bins",
    "height",
    "width",
    "base",
    "median_ms",
    "min_ms",
    "repeats",
    "torch",
    "cuda",
    "cpu",
    "isa",
)


def relative_error(actual: torch.Tensor, expected: torch.Tensor) -> float:
    actual, expected = actual.detach().double().cpu(), expected.detach().double().cpu()
    return float((actual - expected).abs().max() / expected.abs().max().clamp_min(1e-300))


def check_case(seed: int, dtype: torch.dtype, per_bin: int = 3000):
    """A mid-size case, two windows, events leaving the image: the speed-study inputs at 32 x 48."""
    from evdepth.bench.synthetic_inputs import synthetic_cm_inputs

    inputs = synthetic_cm_inputs(
        per_bin, batch_size=2, num_bins=4, height=32, width=48, base=3, max_flow=3.0, seed=seed, dtype=dtype
    )
    return [t.detach() for t in inputs.args()], inputs.base


def run_op(backend, args, base, device: str, weights=None):
    """(iwe, iwt, loss, grad of the loss, grad of sum(w * images)) on ``device``."""
    from evdepth.loss import cm_loss

    args = [t.to(device) for t in args]
    flows = args[5].clone().requires_grad_(True)
    iwe, iwt = backend.warp_splat(*args[:5], flows, base)
    loss = cm_loss(iwe, iwt)
    (grad_loss,) = torch.autograd.grad(loss, flows, retain_graph=True)
    w_e, w_t = (w.to(device=device, dtype=iwe.dtype) for w in weights)
    (grad_lin,) = torch.autograd.grad((iwe * w_e).sum() + (iwt * w_t).sum(), flows)
    return iwe, iwt, loss, grad_loss, grad_lin


def correctness_checks() -> list[tuple[str, float, float]]:
    """(name, error, tolerance) of every CUDA-vs-CPU comparison and the gradcheck (error 0 = passed)."""
    from evdepth.backends.kernel import KernelBackend
    from evdepth.backends.kernel import ops as kernel_ops

    results = []
    for motion in ("iterative", "linear"):
        backend = KernelBackend(motion)
        for dtype, tol in ((torch.float64, 1e-9), (torch.float32, 1e-4)):
            args, base = check_case(seed=1, dtype=dtype)
            g = torch.Generator().manual_seed(2)
            shape = (args[5].shape[0], 2, args[5].shape[1] + 1, *args[5].shape[3:])
            weights = [torch.randn(shape, generator=g, dtype=torch.float64) for _ in range(2)]
            cpu = run_op(backend, args, base, "cpu", weights)
            gpu = run_op(backend, args, base, "cuda", weights)
            # The loss gradient amplifies rounding where iwe is tiny (d avg^2 / d iwe ~ iwt^2 / iwe^3).
            for name, a, b, t in zip(
                ("iwe", "iwt", "loss", "grad_loss", "grad_linear"),
                gpu,
                cpu,
                (tol, tol, tol, 10 * tol, tol),
                strict=True,
            ):
                label = f"{motion}/{str(dtype).removeprefix('torch.')}/{name}"
                results.append((label, relative_error(a, b), t))
    g = torch.Generator().manual_seed(3)
    n, h, w = 10, 8, 9
    xy = torch.stack(
        [torch.randint(2, w - 3, (n,), generator=g), torch.randint(2, h - 3, (n,), generator=g)], 1
    )
    xy = (xy.double() + 0.3 + 0.4 * torch.rand(n, 2, generator=g, dtype=torch.float64)).cuda()
    bin_ = torch.randint(0, 3, (n,), generator=g)
    z = (bin_.double() + 0.1 + 0.8 * torch.rand(n, generator=g, dtype=torch.float64)).cuda()
    p = torch.where(torch.rand(n, generator=g) < 0.5, -1.0, 1.0).double().cuda()
    batch = torch.zeros(n, dtype=torch.int64).cuda()
    flows = (0.3 * torch.randn(1, 3, 2, h, w, generator=g, dtype=torch.float64)).cuda().requires_grad_(True)
    bin_ = bin_.cuda()
    for linear in (False, True):

        def images(f: torch.Tensor, linear: bool = linear):
            iwe, iwt, *_ = kernel_ops.warp_splat(xy, z, bin_, p, batch, f, 2, 64, linear)
            return iwe, iwt

        try:
            ok = torch.autograd.gradcheck(images, (flows,), eps=1e-6, atol=1e-7, rtol=1e-5, nondet_tol=1e-12)
        except RuntimeError as exc:
            print(f"gradcheck failed: {exc}", file=sys.stderr)
            ok = False
        results.append((f"gradcheck_float64/{'linear' if linear else 'iterative'}", 0.0 if ok else 1.0, 0.5))
    return results


def timings(events_per_bin: list[int], warmup: int, repeats: int, cpu_repeats: int) -> list[dict]:
    """One row per (events per bin, device, stage): CUDA with ``warmup`` and ``repeats`` calls, then the CPU
    with one warm-up call and ``cpu_repeats`` calls (none: the CPU is skipped)."""
    from evdepth.backends.kernel import KernelBackend
    from evdepth.bench.machine import available_cpus, cpu_isa, cpu_model, device_name
    from evdepth.bench.synthetic_inputs import synthetic_cm_inputs
    from evdepth.bench.timing import time_call
    from evdepth.loss import cm_loss

    backend = KernelBackend()
    machine = {"torch": torch.__version__, "cuda": torch.version.cuda, "cpu": cpu_model(), "isa": cpu_isa()}
    devices = [("cuda", repeats, warmup)] + ([("cpu", cpu_repeats, 1)] if cpu_repeats > 0 else [])
    rows = []
    for per_bin in events_per_bin:
        inputs = synthetic_cm_inputs(per_bin)  # B = 1, T = 10, 128 x 128, base = T, float32
        for device, reps, warm in devices:
            args = [t.detach().to(device) for t in inputs.args()]
            flows = args[5].clone().requires_grad_(True)

            def forward(args=args, flows=flows, base=inputs.base):
                with torch.no_grad():
                    backend.warp_splat(*args[:5], flows, base)

            def forward_backward(args=args, flows=flows, base=inputs.base):
                flows.grad = None
                iwe, iwt = backend.warp_splat(*args[:5], flows, base)
                cm_loss(iwe, iwt).backward()

            name = (
                device_name(device)
                if device == "cuda"
                else f"{available_cpus()} cpus, {torch.get_num_threads()} threads"
            )
            for stage, fn in (("forward", forward), ("forward_backward", forward_backward)):
                stats = time_call(fn, reps, warm, device)  # CUDA events on the GPU
                rows.append(
                    {
                        "device": device,
                        "device_name": name,
                        "dtype": "float32",
                        "stage": stage,
                        "events_per_bin": per_bin,
                        "num_events": int(args[0].shape[0]),
                        "batch_size": 1,
                        "num_bins": int(flows.shape[1]),
                        "height": int(flows.shape[3]),
                        "width": int(flows.shape[4]),
                        "base": inputs.base,
                        "median_ms": round(stats.median_ms, 4),
                        "min_ms": round(stats.min_ms, 4),
                        "repeats": reps,
                        **machine,
                    }
                )
                print(f"{device:4s} {stage:16s} {per_bin:>7d} ev/bin: median {rows[-1]['median_ms']:9.3f} ms")
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    default_out = Path(os.environ.get("OUT", ".")) / "gpu_check.csv"
    ap.add_argument("--out", type=Path, default=default_out, help=f"timings CSV (default {default_out})")
    ap.add_argument("--events-per-bin", type=int, nargs="+", default=[1000, 10000, 100000])
    ap.add_argument("--warmup", type=int, default=5, help="untimed GPU calls before timing")
    ap.add_argument("--repeats", type=int, default=20, help="timed GPU calls per case")
    ap.add_argument("--cpu-repeats", type=int, default=3, help="timed CPU calls per case (0: skip the CPU)")
    args = ap.parse_args(argv)
    import_from_checkout()
    from evdepth.backends.kernel import loader
    from evdepth.bench.table import write_table
    from evdepth.bench.timing import stopwatch

    if not torch.cuda.is_available():
        print(
            f"gpu_check: no CUDA device (torch {torch.__version__}, torch.version.cuda="
            f"{torch.version.cuda}); nothing to check",
            file=sys.stderr,
        )
        return 2
    try:
        with stopwatch() as build:
            loader.cuda_extension()
        print(f"CUDA op built in {build.wall_s:.1f} s under {loader.build_directory(loader.CUDA_NAME)}")
        loader.cpu_extension()
    except loader.KernelBuildError as exc:
        print(f"gpu_check: {exc}", file=sys.stderr)
        return 2

    failed = []
    for name, err, tol in correctness_checks():
        status = "ok" if err < tol else "FAIL"
        print(f"{status:4s} {name:40s} error {err:.3e} (tolerance {tol:.0e})")
        if err >= tol:
            failed.append(name)
    rows = timings(args.events_per_bin, args.warmup, args.repeats, args.cpu_repeats)
    write_table(rows, args.out, CSV_FIELDS)
    print(f"wrote {args.out}")
    if failed:
        print(f"gpu_check: {len(failed)} check(s) failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
