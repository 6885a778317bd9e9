"""Benchmark of the built-in synthetic event world (evdepth.sim).

Times ``simulate_sequence`` for N sequences and writes one CSV row per sequence plus a final summary
row: events per simulated second, renders per simulated second, compute seconds (wall and CPU) per
simulated second, and sequences per minute. With ``--workers 2`` the sequences run in a process pool
of two, as the data app does, and sequences/min is the pool's throughput.

    python jobs/bench_sim.py --n 4 --duration 2.0 --workers 2 --out outputs/bench_sim.csv
    python jobs/bench_sim.py --scene room_checker --sim log_contrast=1.0 --sim edge_width=0.05
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from evdepth.bench.table import write_table
from evdepth.bench.timing import stopwatch
from evdepth.sim.config import SimConfig
from evdepth.sim.world import simulate_sequence

FIELDS = [
    "seq",
    "scene",
    "motion",
    "height",
    "width",
    "duration_s",
    "n_events",
    "n_renders",
    "n_rejected_renders",
    "events_per_sim_s",
    "renders_per_sim_s",
    "wall_s",
    "cpu_s",
    "wall_s_per_sim_s",
    "cpu_s_per_sim_s",
    "flow_median_px_per_bin",
    "flow_p99_px_per_bin",
    "sequences_per_min",
]


def run_one(args: tuple) -> dict:
    seq, overrides, height, width, duration, bin_duration = args
    cfg = SimConfig(**overrides)
    with stopwatch() as watch:
        sequence = simulate_sequence(
            cfg,
            height=height,
            width=width,
            duration=duration,
            bin_duration=bin_duration,
            bin_cap=None,
            seed=seq,
        )
    wall, cpu = watch.wall_s, watch.cpu_s
    stats = sequence.attrs["sim_stats"]
    speed = np.hypot(sequence.flow[:, 0], sequence.flow[:, 1])
    return {
        "seq": seq,
        "scene": cfg.scene,
        "motion": cfg.motion,
        "height": height,
        "width": width,
        "duration_s": duration,
        "n_events": len(sequence.events),
        "n_renders": stats["n_renders"],
        "n_rejected_renders": stats["n_rejected_renders"],
        "events_per_sim_s": len(sequence.events) / duration,
        "renders_per_sim_s": stats["n_renders"] / duration,
        "wall_s": wall,
        "cpu_s": cpu,
        "wall_s_per_sim_s": wall / duration,
        "cpu_s_per_sim_s": cpu / duration,
        "flow_median_px_per_bin": float(np.median(speed)),
        "flow_p99_px_per_bin": float(np.percentile(speed, 99)),
        "sequences_per_min": 60.0 / wall,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--n", type=int, default=4, help="number of sequences (seeds 0 .. n-1)")
    parser.add_argument("--height", type=int, default=128)
    parser.add_argument("--width", type=int, default=160)
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per sequence")
    parser.add_argument("--bin-duration", type=float, default=0.02, help="bin length [s] for the GT edges")
    parser.add_argument("--scene", default="room_noise")
    parser.add_argument("--motion", default="random6dof")
    parser.add_argument(
        "--sim",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a SimConfig field (repeatable), e.g. --sim log_contrast=1.0",
    )
    parser.add_argument("--workers", type=int, default=1, help="process-pool size (the data app uses 2)")
    parser.add_argument("--out", default="outputs/bench_sim.csv")
    args = parser.parse_args()

    overrides = {"scene": args.scene, "motion": args.motion}
    defaults = SimConfig()
    for item in args.sim:
        name, _, value = item.partition("=")
        if not hasattr(defaults, name):
            parser.error(f"--sim {item}: unknown SimConfig field {name!r}")
        kind = type(getattr(defaults, name))
        overrides[name] = (value.lower() in ("1", "true", "yes")) if kind is bool else kind(value)
    jobs = [(i, overrides, args.height, args.width, args.duration, args.bin_duration) for i in range(args.n)]
    with stopwatch() as watch:
        if args.workers > 1:
            with ProcessPoolExecutor(args.workers) as pool:
                rows = list(pool.map(run_one, jobs))
        else:
            rows = [run_one(job) for job in jobs]
    total = watch.wall_s
    sim_s = args.n * args.duration
    summary = {
        "seq": "all",
        "scene": args.scene,
        "motion": args.motion,
        "height": args.height,
        "width": args.width,
        "duration_s": sim_s,
        "n_events": sum(r["n_events"] for r in rows),
        "n_renders": sum(r["n_renders"] for r in rows),
        "n_rejected_renders": sum(r["n_rejected_renders"] for r in rows),
        "events_per_sim_s": sum(r["n_events"] for r in rows) / sim_s,
        "renders_per_sim_s": sum(r["n_renders"] for r in rows) / sim_s,
        "wall_s": total,
        "cpu_s": sum(r["cpu_s"] for r in rows),
        "wall_s_per_sim_s": sum(r["wall_s"] for r in rows) / sim_s,
        "cpu_s_per_sim_s": sum(r["cpu_s"] for r in rows) / sim_s,
        "flow_median_px_per_bin": float(np.median([r["flow_median_px_per_bin"] for r in rows])),
        "flow_p99_px_per_bin": float(np.median([r["flow_p99_px_per_bin"] for r in rows])),
        "sequences_per_min": 60.0 * args.n / total,
    }
    write_table(rows + [summary], args.out, FIELDS)
    print(
        f"{args.n} x {args.duration} s at {args.height}x{args.width}, scene {args.scene}, "
        f"motion {args.motion}, "
        f"{args.workers} worker(s)"
    )
    print(
        f"events/sim-s {summary['events_per_sim_s']:.3g}  "
        f"renders/sim-s {summary['renders_per_sim_s']:.0f}  "
        f"cpu-s/sim-s {summary['cpu_s_per_sim_s']:.2f}  wall-s/sim-s {summary['wall_s_per_sim_s']:.2f}  "
        f"sequences/min {summary['sequences_per_min']:.2f}  flow median/p99 "
        f"{summary['flow_median_px_per_bin']:.1f}/{summary['flow_p99_px_per_bin']:.1f} px/bin"
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
