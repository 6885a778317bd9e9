"""Speed of the closed loop: simulated seconds per wall-clock second, and where the time goes.

Flies ``--modes`` (default pt and pt_ol) for one flight of ``--duration`` s each at the flight camera's size
(default 128 x 160, kernel backend) and writes, per mode, the simulated s per wall s (goals on 2 CPU cores:
pt >= 1, real time; pt_ol >= 0.5), the wall-clock split render / ESIM / GT depth / network / learning step /
controller / pilot and the process's CPU time per simulated s (all its threads; on a loaded machine below
``threads`` x the wall time, where other processes take the cores), as a CSV and a stacked-bar figure. A
learning mode (pt_ol, tfs) is flown once with each ``--asynchronous`` setting (default both: the serial loop
and the background learning step of ``online.asynchronous``, side by side in one run; a row each, column
``asynchronous``); before the measured flights every variant flies a ``--warmup-flight`` s flight (one-time
costs: primitive creation, first allocations). Without --ckpt the network is random (the speed does not
depend on the weights, except through how much the drone turns, hence how often ESIM renders).

    python jobs/bench_fly.py --out outputs/bench_fly.csv
    python jobs/bench_fly.py --modes pt_ol --threads 1 --out outputs/bench_fly_async_t1.csv
    python jobs/bench_fly.py --threads 1 --duration 5 dataset.height=64 dataset.width=80
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from hydra import compose, initialize_config_module
from matplotlib.figure import Figure
from omegaconf import DictConfig

from evdepth.apps.fly import FlightStudy
from evdepth.atomic import write_csv_rows
from evdepth.bench.machine import cpu_isa, cpu_model
from evdepth.fly.modes import MODES
from evdepth.fly.simulator import PhaseTimes
from evdepth.viz import save_figure

PHASES = list(PhaseTimes().as_dict())


def label(row: dict) -> str:
    """The bar's label: the mode, with ``async`` for an asynchronous learner."""
    return f"{row['mode']}\nasync" if row["asynchronous"] else row["mode"]


def plot(path: Path, rows: list[dict]) -> None:
    """Stacked bars: wall-clock ms per simulated second of each phase, per mode and variant."""
    fig = Figure(figsize=(1.2 + 1.0 * len(rows), 3.5))
    ax = fig.add_subplot(1, 1, 1)
    bottom = [0.0] * len(rows)
    for phase in PHASES:
        values = [r[f"{phase}_ms_per_sim_s"] for r in rows]
        ax.bar([label(r) for r in rows], values, bottom=bottom, label=phase)
        bottom = [b + v for b, v in zip(bottom, values, strict=True)]
    ax.axhline(1000.0, color="k", ls="--", lw=0.8, label="real time")
    ax.set_ylabel("wall-clock ms per simulated s")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def compose_fly(overrides: list[str]) -> DictConfig:
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        return compose("fly", overrides=overrides)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("outputs/bench_fly.csv"))
    ap.add_argument("--modes", nargs="+", default=["pt", "pt_ol"])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per mode")
    ap.add_argument(
        "--warmup-flight",
        type=float,
        default=1.0,
        help="simulated s of each variant's warm-up flight (0: none)",
    )
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--asynchronous",
        nargs="+",
        default=["false", "true"],
        choices=["false", "true"],
        help="online.asynchronous settings a learning mode is flown with",
    )
    ap.add_argument("--ckpt", default=None)
    ap.add_argument("overrides", nargs="*", help="further evdepth-fly overrides")
    args = ap.parse_args()
    base = [
        "flights=1",
        f"threads={args.threads}",
        "record.flights=0",
        "plots.top_views=0",
        "logger.enabled=false",
        "heldout.enabled=false",
        "backend=kernel",
        f"ckpt={args.ckpt}" if args.ckpt else "allow_random_checkpoint=true",
        *args.overrides,
    ]
    import torch

    torch.set_num_threads(args.threads)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        # The depth scale the study would fly (it sets how much the drone turns), calibrated once.
        calibration = FlightStudy(compose_fly([f"modes=[{','.join(args.modes)}]", *base]), Path(tmp))
        scale = calibration.calibrate() or calibration.setup.depth_scale
        variants = [
            (mode, asynchronous)
            for mode in args.modes
            for asynchronous in (args.asynchronous if MODES[mode].learns else ["false"])
        ]

        def study(mode: str, asynchronous: str, duration: float) -> FlightStudy:
            return FlightStudy(
                compose_fly(
                    [
                        f"modes=[{mode}]",
                        f"duration={duration}",
                        f"online.asynchronous={asynchronous}",
                        f"perception.depth_scale={scale}",
                        *base,
                    ]
                ),
                Path(tmp),
            )

        if args.warmup_flight > 0:
            for mode, asynchronous in variants:
                study(mode, asynchronous, args.warmup_flight).fly_mode(mode)
        for mode, asynchronous in variants:
            flight_study = study(mode, asynchronous, args.duration)
            cpu_started = time.process_time()
            result = flight_study.fly_mode(mode)
            cpu = time.process_time() - cpu_started
            simulated = result.records[0].t_edges[-1]
            row = {
                "mode": mode,
                "asynchronous": asynchronous == "true",
                "height": calibration.height,
                "width": calibration.width,
                "threads": args.threads,
                "simulated_s": simulated,
                "sim_s_per_wall_s": round(result.sim_s_per_wall_s, 4),
                "cpu_ms_per_sim_s": round(1e3 * cpu / simulated, 2),
            }
            row |= {
                f"{p}_ms_per_sim_s": round(1e3 * v / simulated, 2) for p, v in result.times.as_dict().items()
            }
            row |= {"cpu": cpu_model(), "isa": cpu_isa()}
            rows.append(row)
            split = ", ".join(f"{p} {row[f'{p}_ms_per_sim_s']:.0f}" for p in PHASES)
            name = f"{mode}{' async' if row['asynchronous'] else ''}"
            print(f"{name}: {row['sim_s_per_wall_s']:.3f} sim s / wall s; ms per sim s: {split}", flush=True)
    write_csv_rows(args.out, list(rows[0]), rows)
    plot(args.out.with_suffix(".png"), rows)
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
