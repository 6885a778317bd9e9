"""The speed study on a bare PyTorch machine (e.g. a GPU box without hydra, mlflow or an evdepth install).

Runs the same measurement core as ``evdepth-bench`` (:mod:`evdepth.bench`) from this repository checkout and
writes the same CSV schema. Only PyTorch and numpy are needed; matplotlib is optional (``--figure``). Merge
the CSV into a figure with the rest of the study on a machine that has the full environment:

    python jobs/gpu_speed_study.py --out $OUT/gpu_speed_study.csv                  # CUDA cases
    python jobs/gpu_speed_study.py --devices cpu cuda --threads 16 --out study.csv  # CPU too
    evdepth-bench bench.backend=[] bench.pipeline.enabled=false extra_csv=[study.csv]   # the figure

The kernel backend JIT-builds its CUDA op on first use (cached under ``.cache/``; build time:
``docs/benchmarks.md`` §5).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from checkout import REPO, import_from_checkout  # noqa: E402  (jobs/checkout.py)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from evdepth.bench.study_config import PAPER_EVENTS_PER_BIN

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=REPO / "outputs" / "gpu_speed_study.csv", help="CSV to write")
    ap.add_argument("--devices", nargs="+", default=["cuda"], choices=["cpu", "cuda"])
    ap.add_argument("--backends", nargs="+", default=["naive", "batched", "kernel"])
    ap.add_argument("--events-per-bin", nargs="+", type=int, default=list(PAPER_EVENTS_PER_BIN))
    ap.add_argument("--batch-size", type=int, default=1)
    ap.add_argument("--num-bins", type=int, default=10)
    ap.add_argument("--height", type=int, default=128)
    ap.add_argument("--width", type=int, default=128)
    ap.add_argument("--padding-fraction", type=float, default=0.1)
    ap.add_argument("--naive-max-events-per-bin", type=int, default=10)
    ap.add_argument("--batched-max-events-per-bin", type=int, default=1_000_000)
    ap.add_argument("--threads", type=int, default=None, help="CPU threads (default: all CPUs)")
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--min-repeats", type=int, default=3)
    ap.add_argument("--budget-s", type=float, default=10.0, help="timing budget per phase, seconds")
    ap.add_argument("--no-pipeline", action="store_true", help="skip the online learning step view")
    ap.add_argument("--pipeline-events-per-bin", nargs="+", type=int, default=[10_000])
    ap.add_argument("--figure", type=Path, default=None, help="also write the figure (needs matplotlib)")
    ap.add_argument("--worker", nargs=2, metavar=("SPEC", "ROWS"), help=argparse.SUPPRESS)
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    import_from_checkout()
    args = parse_args(argv)
    from evdepth.bench.study import run_worker

    if args.worker:  # a fresh measuring process started by the study itself
        run_worker(*args.worker)
        return 0

    from evdepth.bench.records import write_csv
    from evdepth.bench.study import cuda_unavailable_reason, run_study
    from evdepth.bench.study_config import CMStudyConfig, PipelineConfig, StudyConfig
    from evdepth.bench.summary import format_ratios, kernel_ratios
    from evdepth.bench.timing import TimingPolicy

    no_cuda = cuda_unavailable_reason()
    if "cuda" in args.devices and no_cuda is not None:
        print(
            f"gpu_speed_study: --devices {' '.join(args.devices)} needs CUDA, but {no_cuda}; nothing "
            "measured (the CPU study: --devices cpu, or evdepth-bench)",
            file=sys.stderr,
        )
        return 2
    caps = {
        "naive": args.naive_max_events_per_bin,
        "batched": args.batched_max_events_per_bin,
        "kernel": max(args.events_per_bin),
    }
    config = StudyConfig(
        cm=CMStudyConfig(
            backend=tuple(args.backends),
            events_per_bin=tuple(args.events_per_bin),
            device=tuple(args.devices),
            batch_size=args.batch_size,
            num_bins=args.num_bins,
            height=args.height,
            width=args.width,
            padding_fraction=args.padding_fraction,
            max_events_per_bin={"cpu": caps, "cuda": caps},
        ),
        pipeline=PipelineConfig(
            enabled=not args.no_pipeline,
            events_per_bin=tuple(args.pipeline_events_per_bin),
            device=tuple(args.devices),
        ),
        timing=TimingPolicy(
            warmup=args.warmup, repeats=args.repeats, min_repeats=args.min_repeats, budget_s=args.budget_s
        ),
        threads=args.threads,
    )
    result = run_study(
        config,
        worker_command=[sys.executable, str(Path(__file__).resolve()), "--worker"],
        on_case_done=lambda rows: write_csv(rows, args.out),  # a partial CSV survives a time-out
    )
    path = write_csv(result.rows, args.out)
    print(f"{len(result.rows)} rows -> {path}")
    print(format_ratios(kernel_ratios(result.rows, phases=("warp+splat", "backward", "total"))))
    for case, reason in result.skipped:
        print(f"skipped {case}: {reason}")
    for failure in result.failures:
        print(f"FAILED {failure.case}: {failure.reason}")
    if args.figure is not None:
        from evdepth.bench.figure import plot_cm_study

        print(f"figure -> {plot_cm_study(result.rows, args.figure)}")
    return 1 if result.failures else 0


if __name__ == "__main__":
    sys.exit(main())
