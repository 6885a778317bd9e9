"""Quick CPU speed comparison of the kernel backend against the batched PyTorch backend.

Forward + backward of the CM loss (docs/design.md §4) through ``warp_splat`` on the speed-study inputs
(:func:`evdepth.bench.synthetic_inputs.synthetic_cm_inputs`: B = 1, T = 10, 128 x 128, base = T, float32, 10%
padding per bin) at each events-per-bin value and thread count; the median wall time of the repeats after one
warm-up call (which also JIT-builds the kernel), and the process CPU time per call (``cpu_ms``: on a machine
shared with other work, wall time >> cpu_ms / threads shows contention). Writes one CSV row per (backend,
events per bin, threads) with the kernel's speed-up over batched (wall-time medians) and the machine (torch
version, logical CPUs, CPU model and SIMD extension: :mod:`evdepth.bench.machine`) and the kernel's build
(``kernel_isa``: the vector variant compiled, ``avx512``, ``avx2`` or ``scalar``).

    python jobs/bench_kernel.py                                   # 10k and 100k events/bin, 1 and 2 threads
    python jobs/bench_kernel.py --events-per-bin 10000 --threads 2 --out kernel_vs_batched.csv
    EVDEPTH_KERNEL_CFLAGS="-mavx2 -mfma" python jobs/bench_kernel.py   # the AVX2 build (stand-in on AVX-512)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

sys.path.insert(0, str(Path(__file__).resolve().parent))
import torch  # noqa: E402
from checkout import import_from_checkout  # noqa: E402  (jobs/checkout.py)

if TYPE_CHECKING:
    from evdepth.bench.timing import TimingStats

REPO = Path(__file__).resolve().parents[1]
CSV_FIELDS = (
    "backend",
    "events_per_bin",
    "num_events",
    "threads",
    "median_ms",
    "min_ms",
    "cpu_ms",
    "repeats",
    "speedup_vs_batched",
    "torch",
    "cpus",
    "cpu",
    "isa",
    "kernel_isa",
)


def time_forward_backward(backend, inputs, repeats: int) -> TimingStats:
    """Wall and process CPU times of ``repeats`` forward + backward calls after one warm-up."""
    from evdepth.bench.timing import time_call
    from evdepth.loss import cm_loss

    args = [t.detach() for t in inputs.args()]
    flows = args[5].clone().requires_grad_(True)

    def step() -> None:
        flows.grad = None
        iwe, iwt = backend.warp_splat(*args[:5], flows, inputs.base)
        cm_loss(iwe, iwt, backend=backend).backward()

    return time_call(step, repeats, warmup=1)  # the warm-up call also JIT-builds the kernel


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=REPO / "outputs" / "bench_kernel.csv", help="CSV to write")
    ap.add_argument("--events-per-bin", type=int, nargs="+", default=[10000, 100000])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch.set_num_threads values")
    ap.add_argument("--repeats", type=int, default=5, help="timed calls per case (the median is reported)")
    args = ap.parse_args(argv)
    import_from_checkout()
    from evdepth.backends import get_backend
    from evdepth.bench.machine import available_cpus, cpu_isa, cpu_model, kernel_build_isa
    from evdepth.bench.synthetic_inputs import synthetic_cm_inputs
    from evdepth.bench.table import write_table

    machine = {"torch": torch.__version__, "cpus": available_cpus(), "cpu": cpu_model(), "isa": cpu_isa()}
    machine["kernel_isa"] = kernel_build_isa("cpu")
    backends = {name: get_backend(name) for name in ("batched", "kernel")}
    rows = []
    for per_bin in args.events_per_bin:
        inputs = synthetic_cm_inputs(per_bin)
        for threads in args.threads:
            torch.set_num_threads(threads)
            medians = {}
            for name, backend in backends.items():
                stats = time_forward_backward(backend, inputs, args.repeats)
                medians[name] = stats.median_ms
                rows.append(
                    {
                        "backend": name,
                        "events_per_bin": per_bin,
                        "num_events": int(inputs.args()[0].shape[0]),
                        "threads": threads,
                        "median_ms": round(stats.median_ms, 3),
                        "min_ms": round(stats.min_ms, 3),
                        "cpu_ms": round(stats.cpu_median_ms, 3),
                        "repeats": args.repeats,
                        "speedup_vs_batched": "",
                        **machine,
                    }
                )
            speedup = medians["batched"] / medians["kernel"]
            rows[-1]["speedup_vs_batched"] = round(speedup, 2)
            print(
                f"{per_bin:>7d} ev/bin, {threads} thread(s), {machine['kernel_isa']} build: "
                f"batched {medians['batched']:8.1f} ms, "
                f"kernel {medians['kernel']:7.2f} ms (cpu {rows[-1]['cpu_ms']:.1f} ms), "
                f"speed-up {speedup:5.1f}x"
            )
    write_table(rows, args.out, CSV_FIELDS)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
