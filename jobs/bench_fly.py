"""Speed of the closed loop: simulated seconds per wall-clock second, and where the time goes.

Flies ``--modes`` (default pt and pt_ol) for one flight of ``--duration`` s each at the flight camera's size
(default 128 x 160, kernel backend) and writes, per mode, the simulated s per wall s (goals on 2 CPU cores:
pt >= 1, real time; pt_ol >= 0.5) and the wall-clock split render / ESIM / GT depth / network / learning step
/ controller / pilot, as a CSV and a stacked-bar figure. Without --ckpt the network is random (the speed
does not depend on the weights, except through how much the drone turns, hence how often ESIM renders).

    python jobs/bench_fly.py --out outputs/bench_fly.csv
    python jobs/bench_fly.py --threads 1 --duration 5 dataset.height=64 dataset.width=80
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from hydra import compose, initialize_config_module
from matplotlib.figure import Figure

from evdepth.apps.fly import FlightStudy
from evdepth.atomic import write_csv_rows
from evdepth.bench.machine import cpu_isa, cpu_model
from evdepth.fly.simulator import PhaseTimes
from evdepth.viz import save_figure

PHASES = list(PhaseTimes().as_dict())


def plot(path: Path, rows: list[dict]) -> None:
    """Stacked bars: wall-clock ms per simulated second of each phase, per mode."""
    fig = Figure(figsize=(5, 3.5))
    ax = fig.add_subplot(1, 1, 1)
    bottom = [0.0] * len(rows)
    for phase in PHASES:
        values = [r[f"{phase}_ms_per_sim_s"] for r in rows]
        ax.bar([r["mode"] for r in rows], values, bottom=bottom, label=phase)
        bottom = [b + v for b, v in zip(bottom, values, strict=True)]
    ax.axhline(1000.0, color="k", ls="--", lw=0.8, label="real time")
    ax.set_ylabel("wall-clock ms per simulated s")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("outputs/bench_fly.csv"))
    ap.add_argument("--modes", nargs="+", default=["pt", "pt_ol"])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per mode")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--ckpt", default=None)
    ap.add_argument("overrides", nargs="*", help="further evdepth-fly overrides")
    args = ap.parse_args()
    overrides = [
        f"modes=[{','.join(args.modes)}]",
        "flights=1",
        f"duration={args.duration}",
        f"threads={args.threads}",
        "record.flights=0",
        "plots.top_views=0",
        "logger.enabled=false",
        "backend=kernel",
        f"ckpt={args.ckpt}" if args.ckpt else "allow_random_checkpoint=true",
        *args.overrides,
    ]
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        cfg = compose("fly", overrides=overrides)
    import torch

    torch.set_num_threads(args.threads)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        study = FlightStudy(cfg, Path(tmp))
        study.calibrate()  # the depth scale the study would fly (it sets how much the drone turns)
        for mode in study.modes:
            result = study.fly_mode(mode)
            simulated = result.records[0].t_edges[-1]
            row = {
                "mode": mode,
                "height": cfg.dataset.height,
                "width": cfg.dataset.width,
                "threads": args.threads,
                "simulated_s": simulated,
                "sim_s_per_wall_s": round(result.sim_s_per_wall_s, 4),
            }
            row |= {
                f"{p}_ms_per_sim_s": round(1e3 * v / simulated, 2) for p, v in result.times.as_dict().items()
            }
            row |= {"cpu": cpu_model(), "isa": cpu_isa()}
            rows.append(row)
            split = ", ".join(f"{p} {row[f'{p}_ms_per_sim_s']:.0f}" for p in PHASES)
            print(f"{mode}: {row['sim_s_per_wall_s']:.3f} sim s / wall s; ms per sim s: {split}", flush=True)
    write_csv_rows(args.out, list(rows[0]), rows)
    plot(args.out.with_suffix(".png"), rows)
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
