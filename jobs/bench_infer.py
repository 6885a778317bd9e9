"""Inference throughput of ``evdepth-infer`` (docs/design.md §8.5): bins/s against real time.

The app's own loop (:func:`evdepth.infer.infer_sequence`: reading, the network bin by bin, the IWE of each
window, drawing, MP4 encoding, PNGs) over the first bins of a synthetic sequence (generated once into the
cache, 128 x 160 at 20 ms bins by default), per torch thread count, with the app's default settings
(conf/infer.yaml: window, panel scale, png_every). The network is a freshly initialised ``DepthPoseNet``
(its speed does not depend on the weights) unless ``--ckpt`` names one.

Rows (CSV): threads, height, width, bin_ms, bins, seconds, bins_per_s, real_time_factor (bins/s x bin
duration; >= 1 is real time), the split into network / iwe / output seconds, the CPU seconds of the process,
the main thread (the network with one torch thread) and the output thread, ``bins_per_s_two_free_cores``
(bins over the busier thread's CPU seconds with one torch thread, over half the process's otherwise: the
rate on two cores nobody else uses, which a shared machine's wall time cannot show), the backend, the CPU
model and ISA, the 1-minute load average of the machine during the run (above the core count: contended).

    python jobs/bench_infer.py --out outputs/bench_infer.csv
    python jobs/bench_infer.py --threads 1 2 --bins 500 --dataset conf/dataset/synthetic_street.yaml
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import torch
from omegaconf import OmegaConf

from evdepth.backends import get_backend
from evdepth.bench.machine import cpu_isa, cpu_model
from evdepth.bench.table import write_table
from evdepth.conf import dataset_config
from evdepth.data.cache import ensure_dataset
from evdepth.data.format import SequenceFile
from evdepth.eval.weights import load_weights
from evdepth.infer import InferenceSettings, infer_sequence
from evdepth.model import DepthPoseNet

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATASET = REPO / "conf" / "dataset" / "synthetic.yaml"
APP_CONFIG = REPO / "conf" / "infer.yaml"
LOSS_CONFIG = REPO / "conf" / "loss" / "default.yaml"


@dataclass
class Row:
    threads: int
    height: int
    width: int
    bin_ms: float
    bins: int
    seconds: float
    bins_per_s: float
    real_time_factor: float
    network_s: float
    iwe_s: float
    output_s: float
    process_cpu_s: float
    main_thread_cpu_s: float
    output_thread_cpu_s: float
    bins_per_s_two_free_cores: float
    backend: str
    load_avg_1min: float
    cpu: str
    isa: str


def sequence_file(dataset_yaml: Path, cache_root: str, height: int, width: int, duration: float) -> Path:
    """The first test sequence of the dataset, ``height`` x ``width``, ``duration`` s (generated once)."""
    cfg = dataset_config(dataset_yaml)
    cfg.pop("defaults", None)
    cfg["splits"] = {"train": 0, "val": 0, "test": 1}
    cfg["height"], cfg["width"], cfg["sequence_duration"] = height, width, duration
    return ensure_dataset(cfg, cache_root, num_workers=1, progress=False).files["test"][0]


def app_settings(bins: int, min_events: int) -> InferenceSettings:
    """The app's defaults (conf/infer.yaml, the loss group's window), for the first ``bins`` bins."""
    app = OmegaConf.load(APP_CONFIG)
    loss = OmegaConf.load(LOSS_CONFIG)
    return InferenceSettings(
        window=int(loss.window),
        min_events=min_events,
        max_bins=bins,
        png_every=app.png_every,
        scale=app.render.scale,
        near_percentile=app.render.near_percentile,
        codec=app.video.codec,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", default="outputs/bench_infer.csv")
    parser.add_argument("--dataset", type=Path, default=DEFAULT_DATASET)
    parser.add_argument("--cache-root", default=os.environ.get("EVDEPTH_DATA_DIR", "data_cache"))
    parser.add_argument("--resolution", default="128x160")
    parser.add_argument("--duration", type=float, default=6.0, help="s of the generated sequence")
    parser.add_argument("--bins", type=int, default=250, help="bins timed per thread count")
    parser.add_argument("--threads", type=int, nargs="+", default=[2])
    parser.add_argument("--backend", default="kernel")
    parser.add_argument("--ckpt", default=None, help="network weights (default: a fresh network)")
    args = parser.parse_args(argv)
    height, width = (int(v) for v in args.resolution.lower().split("x"))
    path = sequence_file(args.dataset, args.cache_root, height, width, args.duration)
    torch.manual_seed(0)
    net = DepthPoseNet()
    if args.ckpt:
        load_weights(net, args.ckpt)
    net.eval()
    backend = get_backend(args.backend)
    settings = app_settings(args.bins, int(dataset_config(args.dataset)["min_events_per_bin"]))
    rows = []
    with tempfile.TemporaryDirectory() as out_dir, SequenceFile(path) as sf:
        # One untimed pass: the kernel's first call loads it, the network's first calls warm oneDNN.
        warm = InferenceSettings(**{**settings.__dict__, "max_bins": settings.window, "png_every": None})
        infer_sequence(net, sf, backend, out_dir, warm, device=torch.device("cpu"), progress=False)
        for threads in args.threads:
            torch.set_num_threads(threads)
            result = infer_sequence(
                net, sf, backend, out_dir, settings, device=torch.device("cpu"), progress=False
            )
            used = result.cpu_seconds
            # Each thread on a core of its own (torch with one thread): the busier thread sets the pace.
            critical = (
                max(used["main_thread"], used["output_thread"]) if threads == 1 else used["process"] / 2
            )
            free_cores_rate = result.n_bins / critical
            rows.append(
                Row(
                    threads=threads,
                    height=height,
                    width=width,
                    bin_ms=result.bin_duration * 1e3,
                    bins=result.n_bins,
                    seconds=result.seconds,
                    bins_per_s=result.bins_per_s,
                    real_time_factor=result.real_time_factor,
                    network_s=result.phase_seconds["network"],
                    iwe_s=result.phase_seconds["iwe"],
                    output_s=result.phase_seconds["output"],
                    process_cpu_s=used["process"],
                    main_thread_cpu_s=used["main_thread"],
                    output_thread_cpu_s=used["output_thread"],
                    bins_per_s_two_free_cores=free_cores_rate,
                    backend=args.backend,
                    load_avg_1min=os.getloadavg()[0],
                    cpu=cpu_model(),
                    isa=cpu_isa(),
                )
            )
            print(
                f"{threads} threads, {height}x{width}, {result.bin_duration * 1e3:g} ms bins: "
                f"{result.bins_per_s:.1f} bins/s ({result.real_time_factor:.2f}x real time); "
                f"network {result.phase_seconds['network']:.2f} s, IWE {result.phase_seconds['iwe']:.2f} s, "
                f"output {result.phase_seconds['output']:.2f} s of {result.seconds:.2f} s; CPU s: "
                f"main thread {used['main_thread']:.2f}, output thread {used['output_thread']:.2f}, "
                f"process {used['process']:.2f} -> {free_cores_rate:.1f} bins/s on two free cores",
                file=sys.stderr,
            )
    print(write_table(rows, args.out))


if __name__ == "__main__":
    main()
