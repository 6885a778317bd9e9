"""Benchmark of the built-in synthetic event world (evdepth.sim).

Times ``simulate_sequence`` for N sequences and writes one CSV row per sequence plus a final summary
row: events per simulated second, renders per simulated second, compute seconds (wall and CPU) per
simulated second, and sequences per minute. With ``--workers 2`` the sequences run in a process pool
of two, as the data app does, and sequences/min is the pool's throughput.

``--renderers`` times the renderers instead (``SimConfig.renderer``: numpy and compiled, docs/design.md
§9.3) in one process on one world: each round renders the same ``--poses`` poses along the world's path
with every renderer in turn (interleaved, so load on a shared machine hits both alike), at every
``--threads`` count (torch's intra-op threads, which the compiled renderer uses, and OpenCV's, which the
numpy renderer's texture sampling uses). One CSV row per renderer, thread count and round (ms per render,
wall), then a summary row per renderer and thread count (median and minimum over the rounds, and the
numpy median over this renderer's: the speed-up). ``--dataset`` starts from a dataset's ``sim:`` block
(e.g. the flight arena of ``synthetic_flight``, as ``evdepth-fly`` flies).

    python jobs/bench_sim.py --n 4 --duration 2.0 --workers 2 --out outputs/bench_sim.csv
    python jobs/bench_sim.py --scene room_checker --sim log_contrast=1.0 --sim edge_width=0.05
    python jobs/bench_sim.py --renderers --dataset synthetic_flight --out outputs/bench_render.csv
"""

from __future__ import annotations

import argparse
import dataclasses
from concurrent.futures import ProcessPoolExecutor

import cv2
import numpy as np
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from evdepth.bench.table import write_table
from evdepth.bench.timing import stopwatch
from evdepth.sim.config import RENDERERS, SimConfig
from evdepth.sim.render import Renderer
from evdepth.sim.world import build_world, simulate_sequence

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


RENDER_FIELDS = [
    "renderer",
    "threads",
    "round",
    "scene",
    "height",
    "width",
    "supersample",
    "poses",
    "ms_per_render",
    "ms_per_render_min",
    "speedup_vs_numpy",
]


def sim_config(dataset: str | None, overrides: dict) -> SimConfig:
    """SimConfig from a dataset's ``sim:`` block (Hydra-composed) or the defaults, then ``overrides``."""
    values = {}
    if dataset is not None:
        with initialize_config_module("evdepth.conf", version_base="1.3"):
            values = OmegaConf.to_container(compose(config_name=f"dataset/{dataset}").dataset.sim)
    return SimConfig.from_mapping({**values, **overrides})


def bench_renderers(
    cfg: SimConfig, height: int, width: int, poses: int, rounds: int, threads: list[int], seed: int
) -> list[dict]:
    """Rows of ms per render (wall) of every renderer, interleaved round by round (module docstring)."""
    reference, trajectory, K, _ = build_world(cfg, height=height, width=width, duration=2.0, seed=seed)
    renderers = {
        name: Renderer(
            reference.scene, reference.texture, K, height, width, dataclasses.replace(cfg, renderer=name)
        )
        for name in RENDERERS
    }
    path = [trajectory.pose(t) for t in np.linspace(0.0, 2.0, poses)]
    rows = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for n_threads in threads:
            torch.set_num_threads(n_threads)
            cv2.setNumThreads(n_threads)
            for renderer in renderers.values():  # warm-up: caches, thread pools
                renderer.render(path[0])
            times = {name: [] for name in renderers}
            for i in range(rounds):
                for name, renderer in renderers.items():
                    with stopwatch() as watch:
                        for pose in path:
                            renderer.render(pose)
                    times[name].append(1e3 * watch.wall_s / poses)
                    rows.append(
                        {"renderer": name, "threads": n_threads, "round": i, "ms_per_render": times[name][-1]}
                    )
            numpy_median = float(np.median(times["numpy"]))
            for name, values in times.items():
                median = float(np.median(values))
                rows.append(
                    {
                        "renderer": name,
                        "threads": n_threads,
                        "round": "median",
                        "ms_per_render": median,
                        "ms_per_render_min": min(values),
                        "speedup_vs_numpy": numpy_median / median,
                    }
                )
    common = {
        "scene": cfg.scene,
        "height": height,
        "width": width,
        "supersample": cfg.supersample,
        "poses": poses,
    }
    return [{**common, **row} for row in rows]


def run_one(args: tuple) -> dict:
    seq, values, height, width, duration, bin_duration = args
    cfg = SimConfig(**values)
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
    parser.add_argument("--scene", default=None, help="default: the dataset's, else room_noise")
    parser.add_argument("--motion", default=None, help="default: the dataset's, else random6dof")
    parser.add_argument("--dataset", default=None, help="start from this dataset config's sim: block")
    parser.add_argument(
        "--sim",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a SimConfig field (repeatable), e.g. --sim log_contrast=1.0",
    )
    parser.add_argument("--workers", type=int, default=1, help="process-pool size (the data app uses 2)")
    parser.add_argument("--renderers", action="store_true", help="time the renderers (module docstring)")
    parser.add_argument("--poses", type=int, default=50, help="--renderers: poses per round")
    parser.add_argument("--rounds", type=int, default=10, help="--renderers: rounds per thread count")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="--renderers: thread counts")
    parser.add_argument("--seed", type=int, default=0, help="--renderers: seed of the world")
    parser.add_argument("--out", default="outputs/bench_sim.csv")
    args = parser.parse_args()

    overrides = {k: v for k, v in (("scene", args.scene), ("motion", args.motion)) if v is not None}
    defaults = SimConfig()
    for item in args.sim:
        name, _, value = item.partition("=")
        if not hasattr(defaults, name):
            parser.error(f"--sim {item}: unknown SimConfig field {name!r}")
        kind = type(getattr(defaults, name))
        overrides[name] = (value.lower() in ("1", "true", "yes")) if kind is bool else kind(value)
    cfg = sim_config(args.dataset, overrides)
    if args.renderers:
        rows = bench_renderers(cfg, args.height, args.width, args.poses, args.rounds, args.threads, args.seed)
        write_table(rows, args.out, RENDER_FIELDS)
        print(f"{cfg.scene} at {args.height}x{args.width}, supersample {cfg.supersample}, {args.poses} poses")
        for row in rows:
            if row["round"] == "median":
                print(
                    f"{row['renderer']:9s} {row['threads']} thread(s): {row['ms_per_render']:.3f} ms per "
                    f"render (min {row['ms_per_render_min']:.3f}), {row['speedup_vs_numpy']:.1f}x numpy"
                )
        print(f"wrote {args.out}")
        return
    jobs = [(i, vars(cfg), args.height, args.width, args.duration, args.bin_duration) for i in range(args.n)]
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
        "scene": cfg.scene,
        "motion": cfg.motion,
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
        f"{args.n} x {args.duration} s at {args.height}x{args.width}, scene {cfg.scene}, "
        f"motion {cfg.motion}, "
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
