"""Learning throughput per resolution: online bins/s (incl. the learning step every T bins) and its split into
phases, and offline windows/s, per CM backend and network variant.

Online (docs/design.md §7, §12): batch 1, the net runs forward on every bin of a real synthetic sequence, and
after every window of T bins the window loss (CM + λ·geo), its backward, a gradient clip and an Adam step
follow, then the state is detached — the schedules' own step (:func:`evdepth.train.step.learning_step`,
with the online schedule's λ, its direction and the clip: :func:`online_learning`), timed per
window by its phase timer and split into the phases ``forward`` (the T network forwards), ``cm_loss``
(flow maps from depth and pose, the CM op and the CM loss), ``geo_loss`` (geometric consistency),
``backward`` and ``optimizer`` (gradient clip, Adam step, detach). Offline: B slices stepped in lockstep, one
learning step per window.

Every (backend, variant, batch) of one resolution is timed **interleaved**, one window each in turn, so that
a load on the machine affects all alike. Variants of the network (:data:`VARIANTS`) are A/B candidates of the
learning step's speed: ``default`` is the default path (``DepthPoseNet.forward_window`` batched over time,
channels-last weights), ``per_bin`` the reference (T single-bin forwards, NCHW), ``time_batched`` and
``channels_last`` one of the two optimisations each.

Rows (CSV): mode, backend, variant, batch, height, width, window, windows, threads, bins_per_s,
windows_per_s, the per-window latency (median, p95) and the median of every phase [ms], the CPU model, the CPU
ISA and the kernel's build (``kernel_isa``: avx512, avx2 or scalar); a stacked-bar figure of the phases next
to the CSV (same stem, ``.png``). The compute bound (:mod:`evdepth.bench.roofline`): the network's FLOPs per
window (``net_gflop_forward``, ``net_gflop_backward``), the rates they ran at (``forward_gflops``,
``backward_gflops``: per phase time, so the backward's includes the CM op's and the losses' backward), the
machine's float32 matmul rate timed between the windows (``matmul_gflops``), and ``bins_per_s_bound``: the
bins/s if the network's forward and backward ran at that rate and nothing else took time.

    python jobs/bench_online.py                                     # kernel, 128x160 and 192x344, online
    python jobs/bench_online.py --backends kernel batched --offline-batch 4 --windows 50 --threads 2
    python jobs/bench_online.py --variants per_bin time_batched channels_last default --resolutions 128x160
"""

from __future__ import annotations

import argparse
import itertools
import os
from dataclasses import dataclass, field, replace
from functools import cache
from pathlib import Path

import torch

from evdepth.backends import get_backend
from evdepth.bench.machine import cpu_isa, cpu_model, kernel_build_isa
from evdepth.bench.roofline import MatmulRate, NetworkFlops, network_flops
from evdepth.bench.table import write_table
from evdepth.bench.timing import SplitTimer
from evdepth.conf import dataset_config
from evdepth.data.cache import ensure_dataset
from evdepth.data.stream import EventStream
from evdepth.events.batch import EventBatch
from evdepth.model import DepthPoseNet
from evdepth.train.job_settings import learning_config
from evdepth.train.step import LearningConfig, learning_step

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATASET = REPO / "conf" / "dataset" / "synthetic.yaml"
#: The phases of one learning step, in order (the stacked bars).
PHASES = ("forward", "cm_loss", "geo_loss", "backward", "optimizer")
#: How the step's phases (:data:`evdepth.train.step.STEP_PHASES`) make this benchmark's: its flow maps count
#: to the CM loss.
STEP_PARTS = {"net_forward": "forward", "flow": "cm_loss"}


#: Network variants of the learning step (A/B candidates), as ``DepthPoseNet`` keyword arguments: ``per_bin``
#: is the unmodified reference path (T single-bin forwards, NCHW), ``default`` the default path (the window
#: batched over time, channels-last weights), the others one optimisation each.
VARIANTS: dict[str, dict[str, bool]] = {
    "per_bin": {"batch_over_time": False, "channels_last": False},
    "time_batched": {"batch_over_time": True, "channels_last": False},
    "channels_last": {"batch_over_time": False, "channels_last": True},
    "default": {"batch_over_time": True, "channels_last": True},
}


@cache
def online_learning() -> LearningConfig:
    """The learning settings of ``evdepth-train schedule=online`` (conf/schedule/online.yaml, conf/loss/) with
    the paper's loss: no warp-out guard (this benchmark times the step the speed study times)."""
    from hydra import compose, initialize_config_module

    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=["schedule=online", "loss.guard.weight=0"])
    return learning_config(cfg.schedule, cfg.loss)


def dataset_files(dataset_yaml: Path, cache_root: str, sequences: int, height: int, width: int) -> list[Path]:
    """The first ``sequences`` test sequences of the dataset at ``height`` x ``width`` (generated once)."""
    cfg = dataset_config(dataset_yaml)
    cfg["splits"] = {"train": 0, "val": 0, "test": sequences}  # split sizes are not part of the cache key
    cfg["height"], cfg["width"] = height, width
    return ensure_dataset(cfg, cache_root, num_workers=1, progress=False).files["test"]


@dataclass
class Contender:
    """One timed configuration: its own network, optimiser, streams and timer."""

    backend_name: str
    variant: str
    batch: int
    lr: float
    files: list[Path]
    window: int
    base: int
    seed: int = 0
    loss_scale: float = (
        1.0  # multiplies the loss before backward (1: the schedule's step; see check_loss_curve)
    )
    fused_adam: bool = True  # the schedules' default (schedule.fused_adam); False: PyTorch's default Adam
    own_loss: bool = True  # the backend's own CM loss (the kernel's compiled one); False: the shared loss
    timer: SplitTimer = field(default_factory=lambda: SplitTimer(parts=STEP_PARTS))

    def __post_init__(self) -> None:
        # The online schedule's learning settings (λ, its direction, the clip) but for what this run sets.
        self.learning = replace(
            online_learning(), lr=self.lr, window=self.window, base=self.base, fused_adam=self.fused_adam
        )
        torch.manual_seed(self.seed)
        self.net = DepthPoseNet(**VARIANTS[self.variant])
        self.backend = get_backend(self.backend_name)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=self.lr, fused=self.fused_adam)
        # B parallel streams (B = 1: online) over the same files, offset so the slices differ.
        self.streams = [iter(EventStream(self.files, self.window, passes=100)) for _ in range(self.batch)]
        for b, s in enumerate(self.streams):
            for _ in range(b * 3):
                next(s)
        self.windows_done = 0
        self.flops: NetworkFlops | None = None  # counted on the first window

    def step(self) -> tuple[float, float]:
        """Read one window per stream and run one learning step, timed phase by phase; returns its (CM,
        geometric) loss values (before the step)."""
        items = [next(s) for s in self.streams]
        frames = torch.cat([it.batch.frames for it in items])
        K = torch.cat([it.batch.K for it in items])
        if self.batch == 1:
            events = items[0].batch.windows[0]
            if items[0].first:
                self.net.reset()
        else:
            parts = [it.batch.windows[0] for it in items]
            events = EventBatch(
                xy=torch.cat([p.xy for p in parts]),
                z=torch.cat([p.z for p in parts]),
                bin=torch.cat([p.bin for p in parts]),
                p=torch.cat([p.p for p in parts]),
                batch=torch.cat([torch.full_like(p.batch, b) for b, p in enumerate(parts)]),
                B=self.batch,
                T=self.window,
            )
            if self.windows_done % 10 == 0:
                self.net.reset()
        if self.flops is None:
            self.flops = network_flops(self.net, frames)
        terms = learning_step(
            self.net,
            self.opt,
            self.backend,
            self.learning,
            frames,
            K,
            events,
            own_cm_loss=self.own_loss,
            backward=self._backward,
            timer=self.timer,
        )
        self.windows_done += 1
        return float(terms.cm.detach()), float(terms.geo.detach())

    def _backward(self, loss: torch.Tensor) -> None:
        """The step's backward pass, of the loss times :attr:`loss_scale` (1: exactly the schedules')."""
        (loss * self.loss_scale).backward()


def row_of(
    c: Contender, warmup: int, windows: int, height: int, width: int, machine: dict, matmul_gflops: float
) -> dict:
    per_phase, total = c.timer.stats(skip=warmup), c.timer.total(skip=warmup)
    gflop_forward, gflop_backward = c.flops.forward / 1e9, c.flops.backward / 1e9
    return {
        "mode": "online" if c.batch == 1 else "offline",
        "backend": c.backend_name,
        "variant": c.variant,
        "batch": c.batch,
        "height": height,
        "width": width,
        "window": c.window,
        "windows": windows,
        "threads": torch.get_num_threads(),
        "bins_per_s": c.window * c.batch * windows / (total.total_ms / 1e3),
        "windows_per_s": c.batch * windows / (total.total_ms / 1e3),
        "latency_ms_median": total.median_ms,
        "latency_ms_p95": total.percentile_ms(95),
        **{f"{phase}_ms_median": per_phase[phase].median_ms for phase in PHASES},
        "net_gflop_forward": gflop_forward,
        "net_gflop_backward": gflop_backward,
        "forward_gflops": gflop_forward / (per_phase["forward"].median_ms / 1e3),
        "backward_gflops": gflop_backward / (per_phase["backward"].median_ms / 1e3),
        "matmul_gflops": matmul_gflops,
        "bins_per_s_bound": c.window * c.batch / ((gflop_forward + gflop_backward) / matmul_gflops),
        **machine,
        "kernel_isa": kernel_build_isa("cpu") if c.backend_name == "kernel" else "",
    }


def plot(rows: list[dict], path: Path) -> Path:
    """Stacked bars of the phase medians per (resolution, mode, backend, variant)."""
    from matplotlib.figure import Figure

    from evdepth.viz import save_figure

    fig = Figure(figsize=(max(5.0, 1.3 * len(rows) + 2.5) + 2.2, 5), layout="constrained")
    ax = fig.subplots()
    colours = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")
    for k, row in enumerate(rows):
        bottom = 0.0
        for phase, colour in zip(PHASES, colours, strict=True):
            value = row[f"{phase}_ms_median"]
            ax.bar(k, value, bottom=bottom, color=colour, label=phase if k == 0 else None)
            bottom += value
        ax.text(k, bottom, f"{row['bins_per_s']:.0f} bins/s", ha="center", va="bottom", fontsize=7)
        # The step time if the network's FLOPs ran at the matmul rate and nothing else took time.
        bound_ms = 1e3 * row["window"] * row["batch"] / row["bins_per_s_bound"]
        ax.hlines(
            bound_ms,
            k - 0.4,
            k + 0.4,
            colors="black",
            linestyles="dashed",
            label="network FLOPs at the matmul rate" if k == 0 else None,
        )
    labels = [
        f"{r['height']}x{r['width']}\n{r['mode']} B={r['batch']}\n{r['backend']}"
        + (f" ({r['kernel_isa']})" if r["kernel_isa"] else "")
        + f"\n{r['variant']}"
        for r in rows
    ]
    ax.set_xticks(range(len(rows)), labels, fontsize=7)
    ax.set_ylabel("median time per learning step (T forwards + step) [ms]")
    first = rows[0]
    ax.set_title(
        f"learning step by phase\n{first['cpu']} ({first['isa']}), {first['threads']} thread(s), "
        f"load {first['load_average']}",
        fontsize=8,
    )
    ax.margins(y=0.12)
    # Right of the bars, so that the legend covers none of them.
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return save_figure(fig, path)


def _resolution(text: str) -> tuple[int, int]:
    height, _, width = text.lower().partition("x")
    return int(height), int(width)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=REPO / "outputs" / "bench_online.csv")
    ap.add_argument("--dataset", type=Path, default=DEFAULT_DATASET, help="dataset config YAML (synthetic)")
    ap.add_argument("--cache-root", default=str(REPO / ".cache" / "evdepth" / "bench_data"))
    ap.add_argument("--sequences", type=int, default=2)
    ap.add_argument("--resolutions", type=_resolution, nargs="+", default=[(128, 160), (192, 344)])
    ap.add_argument("--backends", nargs="+", default=["kernel"])
    ap.add_argument("--variants", nargs="+", default=["default"], choices=list(VARIANTS))
    ap.add_argument(
        "--offline-batch", type=int, default=0, help="also time offline steps of this batch (0: no)"
    )
    ap.add_argument("--windows", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--window", type=int, default=10)
    ap.add_argument("--base", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    load_start = " ".join(f"{x:.2f}" for x in os.getloadavg())
    rows = []
    for height, width in args.resolutions:
        files = dataset_files(args.dataset, args.cache_root, args.sequences, height, width)
        batches = [(1, 1e-5)] + ([(args.offline_batch, 1e-4)] if args.offline_batch else [])
        contenders = [
            Contender(name, variant, batch, lr, files, args.window, args.base)
            for name, variant, (batch, lr) in itertools.product(args.backends, args.variants, batches)
        ]
        matmul = MatmulRate()
        for _ in range(args.warmup + args.windows):
            for c in contenders:
                c.step()
            matmul.measure()
        machine = {
            "cpu": cpu_model(),
            "isa": cpu_isa(),
            "load_average": f"{load_start} -> {' '.join(f'{x:.2f}' for x in os.getloadavg())}",
        }
        for c in contenders:
            row = row_of(
                c, args.warmup, args.windows, height, width, machine, matmul.median_gflops(skip=args.warmup)
            )
            print({k: round(v, 2) if isinstance(v, float) else v for k, v in row.items()}, flush=True)
            rows.append(row)
    write_table(rows, args.out)
    print(f"wrote {args.out} and {plot(rows, args.out.with_suffix('.png'))}")


if __name__ == "__main__":
    main()
