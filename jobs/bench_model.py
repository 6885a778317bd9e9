"""Latency of the DepthPoseNet (docs/design.md §6) on CPU: forward, forward+backward, a TBPTT learning step.

Modes, per resolution and batch size (the recurrent state is carried from call to call, as in training):
- ``forward``: one forward pass without gradients (online inference).
- ``forward_backward``: one forward with gradients plus the backward of a scalar of both outputs
  (the state is detached before each step, so each graph spans one bin).
- ``tbptt_step``: ``--tbptt-steps`` forwards with gradients, one backward, one Adam step, then detach
  (one online learning step, docs/design.md §12); reported per learning step.

Each mode runs eagerly and, with ``--compile``, through ``torch.compile`` (a failure is recorded in the
``status`` column instead of aborting). Timings are medians over ``--repeats`` after ``--warmup`` calls.

    python jobs/bench_model.py --threads 2 --out outputs/bench_model.csv
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from dataclasses import dataclass

import torch

from evdepth.bench.machine import cpu_isa, cpu_model
from evdepth.bench.table import write_table
from evdepth.bench.timing import TimingStats, stopwatch, synchronizer, time_call
from evdepth.model import DepthPoseNet

MODES = ("forward", "forward_backward", "tbptt_step")
COMPILE_WARMUP = 3


@dataclass
class Row:
    device: str
    threads: int
    height: int
    width: int
    batch: int
    mode: str
    compiled: bool
    status: str
    warmup_s: float
    median_ms: float
    p10_ms: float
    p90_ms: float
    cpu_ms: float  # median process CPU time per call (all threads): less sensitive to a busy machine
    repeats: int
    bins_per_s: float
    load_avg_1min: float  # of the whole machine during the run: > cores means contended timings
    torch_version: str
    cpu: str  # CPU model
    isa: str  # widest SIMD extension of the CPU


def parse_resolution(text: str) -> tuple[int, int]:
    height, width = (int(v) for v in text.lower().split("x"))
    return height, width


def make_step(
    net: DepthPoseNet, forward: Callable, frame: torch.Tensor, mode: str, tbptt_steps: int
) -> Callable:
    """A closure running one timed unit of ``mode``; ``forward`` is the (possibly compiled) model call."""
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-5)

    def forward_only() -> None:
        with torch.no_grad():
            forward(frame)

    def forward_backward() -> None:
        net.detach()
        depth, pose = forward(frame)
        (depth.mean() + pose.square().mean()).backward()
        net.zero_grad(set_to_none=True)

    def tbptt_step() -> None:
        loss = frame.new_zeros(())
        for _ in range(tbptt_steps):
            depth, pose = forward(frame)
            loss = loss + depth.mean() + pose.square().mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        net.detach()

    return {"forward": forward_only, "forward_backward": forward_backward, "tbptt_step": tbptt_step}[mode]


def time_step(step: Callable, warmup: int, repeats: int, device: torch.device) -> tuple[float, TimingStats]:
    """Run ``warmup`` untimed calls (compilation happens there), then time ``repeats`` calls on ``device``.

    Returns the warm-up wall time [s] and the statistics of the timed calls.
    """
    with stopwatch(synchronizer(device)) as warm:
        for _ in range(warmup):
            step()
    return warm.wall_s, time_call(step, repeats, device=device)


def bench_one(
    args: argparse.Namespace, height: int, width: int, batch: int, mode: str, compiled: bool
) -> Row:
    torch.manual_seed(0)
    device = torch.device(args.device)
    net = DepthPoseNet().to(device)
    frame = torch.poisson(torch.full((batch, 2, height, width), args.event_rate, device=device))
    repeats = args.tbptt_repeats if mode == "tbptt_step" else args.repeats
    status, warmup_s = "ok", math.nan
    timing = dict(
        median_ms=math.nan, p10_ms=math.nan, p90_ms=math.nan, cpu_ms=math.nan, repeats=0, bins_per_s=math.nan
    )
    # Compiled runs start from an empty cache (no dynamic-shape recompiles carried over from other
    # configurations) and warm up for at least the zero-state, carried-state and detached-state calls.
    warmup = max(args.warmup, COMPILE_WARMUP) if compiled else args.warmup
    bins = batch * (args.tbptt_steps if mode == "tbptt_step" else 1)
    try:
        if compiled:
            torch.compiler.reset()
        forward = torch.compile(net) if compiled else net
        step = make_step(net, forward, frame, mode, args.tbptt_steps)
        warmup_s, stats = time_step(step, warmup, repeats, device)
        timing = dict(
            median_ms=round(stats.median_ms, 3),
            p10_ms=round(stats.percentile_ms(10, method="nearest"), 3),
            p90_ms=round(stats.percentile_ms(90, method="nearest"), 3),
            cpu_ms=round(stats.cpu_median_ms, 3),
            repeats=stats.repeats,
            bins_per_s=round(bins * 1e3 / stats.median_ms, 2),
        )
    except Exception as error:  # noqa: BLE001 - a failing compile is a result to record, not a crash
        status = f"failed: {type(error).__name__}: {str(error).splitlines()[0][:200] if str(error) else ''}"
    return Row(
        device=str(device),
        threads=torch.get_num_threads(),
        height=height,
        width=width,
        batch=batch,
        mode=mode,
        compiled=compiled,
        status=status,
        warmup_s=round(warmup_s, 2),
        **timing,
        load_avg_1min=round(os.getloadavg()[0], 2),
        torch_version=torch.__version__,
        cpu=cpu_model(),
        isa=cpu_isa(),
    )


def main(argv: list[str] | None = None) -> list[Row]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="outputs/bench_model.csv", help="CSV file written atomically")
    parser.add_argument("--threads", type=int, default=2, help="torch intra-op threads")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--resolutions", nargs="+", type=parse_resolution, default=[(128, 160), (256, 320)])
    parser.add_argument("--batches", nargs="+", type=int, default=[1, 8])
    parser.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--tbptt-steps", type=int, default=10, help="forwards per learning step")
    parser.add_argument("--tbptt-repeats", type=int, default=5)
    parser.add_argument("--event-rate", type=float, default=0.3, help="mean events per pixel per polarity")
    parser.add_argument(
        "--compile", action=argparse.BooleanOptionalAction, default=True, help="also torch.compile"
    )
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)

    rows: list[Row] = []
    for height, width in args.resolutions:
        for batch in args.batches:
            for mode in args.modes:
                for compiled in (False, True) if args.compile else (False,):
                    row = bench_one(args, height, width, batch, mode, compiled)
                    rows.append(row)
                    print(
                        f"{height}x{width} B={batch} {mode:16s} compiled={compiled!s:5s} "
                        f"median {row.median_ms:9.2f} ms  {row.bins_per_s:8.1f} bins/s  "
                        f"warm-up {row.warmup_s:6.1f} s  {row.status}",
                        flush=True,
                    )
                    write_table(rows, args.out)  # after every row, so an interrupted run keeps its results
    print(f"wrote {args.out}")
    return rows


if __name__ == "__main__":
    main()
