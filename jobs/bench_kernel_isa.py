"""Side-by-side speed of the kernel's ISA builds (and of the batched backend) in one process.

Each build of the CPU op (``native``: the default ``-march=native``; ``avx2``: ``-mavx2 -mfma``; ``portable``:
no ISA flags, the scalar reference) is compiled under its own module name and loaded into this process, and
all are timed **interleaved**: every round times each build and the batched backend in turn (forward + CM
loss + backward, the speed-study inputs of :func:`evdepth.bench.synthetic_inputs.synthetic_cm_inputs`: B = 1,
T = 10, 128 x 128, base = T, float32, 10 % padding), so that a load on the machine affects all alike and the
ratios stay meaningful. Reported per (build, events per bin, threads): the median over rounds of each round's
median wall time, the speed-up over batched and over the portable build.

Writes ``<out>.csv`` and ``<out>.png`` (bars per build; title: CPU, threads, load average).

    python jobs/bench_kernel_isa.py                                   # 10k events/bin, 1 thread, 5 rounds
    python jobs/bench_kernel_isa.py --events-per-bin 10000 100000 --threads 1 2 --out outputs/kernel_isa
"""

from __future__ import annotations

import argparse
import functools
import os
import statistics
import sys
import types
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import torch  # noqa: E402
from checkout import import_from_checkout  # noqa: E402  (jobs/checkout.py)

REPO = Path(__file__).resolve().parents[1]
#: Build name -> EVDEPTH_KERNEL_CFLAGS (None: unset, the default -march=native).
BUILD_FLAGS: dict[str, str | None] = {"native": None, "avx2": "-mavx2 -mfma", "portable": ""}
CSV_FIELDS = (
    "backend",
    "build",
    "kernel_isa",
    "events_per_bin",
    "threads",
    "median_ms",
    "min_round_ms",
    "max_round_ms",
    "rounds",
    "repeats",
    "speedup_vs_batched",
    "speedup_vs_portable",
    "cpu",
    "load_average",
)


def build_extension(build: str) -> types.ModuleType:
    """The CPU op compiled with the ISA flags of ``build`` (:data:`BUILD_FLAGS`) under its own module name
    (``evdepth_cm_cpu_<build>``: one process can load several builds side by side only under distinct names),
    in the kernel cache's ``bench`` folder, a sub-folder per flags (built once, then cached)."""
    from torch.utils.cpp_extension import load

    from evdepth.backends.kernel import loader

    flags = BUILD_FLAGS[build]
    isa_flags = list(loader.DEFAULT_ISA_CFLAGS) if flags is None else flags.split()
    cflags = [*loader.BASE_CFLAGS, *isa_flags]
    name = f"{loader.CPU_NAME}_{build}"
    tag = f"{loader.build_isa(tuple(cflags))}-{loader.build_fingerprint(cflags)}"
    folder = loader.kernel_cache_dir() / "bench" / f"{name}-torch{torch.__version__}-{tag}".replace("+", "_")
    folder.mkdir(parents=True, exist_ok=True)
    return load(
        name=name,
        sources=[str(loader.SOURCE_DIR / s) for s in loader.CPU_SOURCES],
        extra_include_paths=[str(loader.SOURCE_DIR)],
        build_directory=str(folder),
        extra_cflags=cflags,
        extra_ldflags=list(loader.BASE_LDFLAGS),
    )


def time_interleaved(
    contenders: dict, builds: dict[str, types.ModuleType], inputs, rounds: int, repeats: int
) -> dict[str, list[float]]:
    """Per contender (``kernel/<build>`` or ``batched``), the median wall time [ms] of ``repeats`` forward +
    CM loss + backward calls in each of ``rounds`` rounds; every round times every contender in turn."""
    from evdepth.backends.kernel import loader
    from evdepth.bench.timing import time_call
    from evdepth.loss import cm_loss

    tensors = [t.detach() for t in inputs.args()]
    flows = tensors[5].clone().requires_grad_(True)

    def step(backend) -> None:
        flows.grad = None
        iwe, iwt = backend.warp_splat(*tensors[:5], flows, inputs.base)
        cm_loss(iwe, iwt, backend=backend).backward()

    times: dict[str, list[float]] = {name: [] for name in contenders}
    for _ in range(rounds):
        for name, backend in contenders.items():
            if name.startswith("kernel/"):
                # The op looks its extension up at every call: point it at this build.
                ext = builds[name.partition("/")[2]]
                loader.cpu_extension = functools.partial(lambda e: e, ext)
            times[name].append(time_call(functools.partial(step, backend), repeats, warmup=1).median_ms)
    return times


def _load_average() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else ""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=REPO / "outputs" / "bench_kernel_isa", help="CSV/PNG stem")
    ap.add_argument("--builds", nargs="+", default=list(BUILD_FLAGS), choices=list(BUILD_FLAGS))
    ap.add_argument("--events-per-bin", type=int, nargs="+", default=[10000])
    ap.add_argument("--threads", type=int, nargs="+", default=[1])
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (each times every build)")
    ap.add_argument("--repeats", type=int, default=5, help="timed calls per build and round")
    ap.add_argument("--no-batched", action="store_true", help="do not time the batched backend")
    args = ap.parse_args(argv)
    import_from_checkout()
    from evdepth.backends import get_backend
    from evdepth.backends.kernel import KernelBackend
    from evdepth.bench.machine import cpu_model
    from evdepth.bench.synthetic_inputs import synthetic_cm_inputs
    from evdepth.bench.table import write_table

    builds = {name: build_extension(name) for name in args.builds}
    load_start = _load_average()
    contenders = {f"kernel/{name}": KernelBackend() for name in builds}
    if not args.no_batched:
        contenders["batched"] = get_backend("batched")
    rows = []
    for per_bin in args.events_per_bin:
        inputs = synthetic_cm_inputs(per_bin)
        for threads in args.threads:
            torch.set_num_threads(threads)
            rounds = time_interleaved(contenders, builds, inputs, args.rounds, args.repeats)
            medians = {name: statistics.median(ms) for name, ms in rounds.items()}
            for name, ms in rounds.items():
                backend, _, build = name.partition("/")
                row = {
                    "backend": backend,
                    "build": build,
                    "kernel_isa": builds[build].isa() if build else "",
                    "events_per_bin": per_bin,
                    "threads": threads,
                    "median_ms": round(medians[name], 3),
                    "min_round_ms": round(min(ms), 3),
                    "max_round_ms": round(max(ms), 3),
                    "rounds": args.rounds,
                    "repeats": args.repeats,
                    "speedup_vs_batched": round(medians["batched"] / medians[name], 2)
                    if "batched" in medians
                    else "",
                    "speedup_vs_portable": (
                        round(medians["kernel/portable"] / medians[name], 3)
                        if "kernel/portable" in medians
                        else ""
                    ),
                    "cpu": cpu_model(),
                    "load_average": f"{load_start} -> {_load_average()}",
                }
                rows.append(row)
                print(
                    f"{per_bin:>7d} ev/bin, {threads} thr, {name:16s} {row['kernel_isa']:7s} "
                    f"{row['median_ms']:9.2f} ms  vs batched {row['speedup_vs_batched']}x  "
                    f"vs portable {row['speedup_vs_portable']}x",
                    flush=True,
                )
    csv_path = write_table(rows, args.out.with_suffix(".csv"), CSV_FIELDS)
    png_path = plot(rows, args.out.with_suffix(".png"))
    print(f"wrote {csv_path} and {png_path}")
    return 0


def plot(rows: list[dict], path: Path) -> Path:
    """Bars of the median time per build (and batched), one panel per (events per bin, threads)."""
    from matplotlib.figure import Figure

    from evdepth.viz import save_figure

    cases = sorted({(r["events_per_bin"], r["threads"]) for r in rows})
    fig = Figure(figsize=(max(6.0, 4.5 * len(cases)), 4.5), layout="constrained")
    axes = fig.subplots(1, len(cases), squeeze=False)[0]
    for ax, (per_bin, threads) in zip(axes, cases, strict=True):
        case = [r for r in rows if (r["events_per_bin"], r["threads"]) == (per_bin, threads)]
        labels = [f"{r['build']}\n({r['kernel_isa']})" if r["build"] else r["backend"] for r in case]
        values = [r["median_ms"] for r in case]
        ax.bar(range(len(case)), values, color=["tab:blue" if r["build"] else "tab:orange" for r in case])
        for k, (r, v) in enumerate(zip(case, values, strict=True)):
            note = f"{v:.1f} ms" + (
                f"\n{r['speedup_vs_batched']}x" if r["build"] and r["speedup_vs_batched"] else ""
            )
            ax.text(k, v, note, ha="center", va="bottom", fontsize=7)
        ax.set_yscale("log")
        ax.set_xticks(range(len(case)), labels, fontsize=8)
        ax.set_ylabel("forward + CM loss + backward [ms], median")
        ax.set_title(f"{per_bin} events/bin, {threads} thread(s)", fontsize=9)
    fig.suptitle(
        f"kernel ISA builds vs batched\n{rows[0]['cpu']}; load average {rows[0]['load_average']}", fontsize=9
    )
    return save_figure(fig, path)


if __name__ == "__main__":
    sys.exit(main())
