"""Learning throughput: online bins/s (incl. the learning step every T bins), offline windows/s per backend.

Online (docs/design.md §7, §12): batch 1, the net runs forward on every bin of a real synthetic sequence, and
after every window of T bins the window loss (CM + λ·geo), its backward, a gradient clip and an Adam step
follow, then the state is detached — exactly the online schedule's step (evdepth.train.online), timed per
window. Offline: B slices stepped in lockstep, one learning step per window, windows/s per CM backend.

Rows (CSV): mode, backend, batch, height, width, window, windows, bins_per_s, windows_per_s, and the
per-window latency (median, p95) with its split into forward (all T bins) and loss + backward + step [ms].

    python jobs/bench_online.py --out outputs/bench_online.csv                # kernel and batched
    python jobs/bench_online.py --backends kernel --windows 50 --threads 2
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from omegaconf import OmegaConf

from evdepth.backends import get_backend
from evdepth.bench.table import write_table
from evdepth.bench.timing import SplitTimer
from evdepth.data.cache import ensure_dataset
from evdepth.data.stream import EventStream
from evdepth.events.batch import EventBatch
from evdepth.loss.window import window_loss
from evdepth.model import DepthPoseNet

DEFAULT_DATASET = Path(__file__).resolve().parents[1] / "conf" / "dataset" / "synthetic.yaml"


def _dataset_files(dataset_yaml: Path, cache_root: str, sequences: int) -> list[Path]:
    cfg = OmegaConf.to_container(OmegaConf.load(dataset_yaml), resolve=True)
    cfg.pop("defaults", None)
    cfg["splits"] = {"train": 0, "val": 0, "test": sequences}  # split sizes are not part of the cache key
    return ensure_dataset(cfg, cache_root, num_workers=2).files["test"]


def _learning_step(
    net, opt, frames, K, events, backend, base, geo_weight, grad_clip, timer: SplitTimer
) -> None:
    """One window: forward per bin (part ``forward``), then window loss, backward, clip, Adam step, detach
    (part ``loss_step``), each timed by ``timer``."""
    with timer.measure("forward"):
        depths, poses = zip(*(net(frames[:, k]) for k in range(frames.shape[1])), strict=True)
    with timer.measure("loss_step"):
        depth, pose = torch.stack(depths, 1), torch.stack(poses, 1)
        terms = window_loss(depth, pose, K, events, backend, base=base, geo_weight=geo_weight)
        opt.zero_grad(set_to_none=True)
        terms.total.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), grad_clip)
        opt.step()
        net.detach()


def bench(
    files: list[Path],
    backend_name: str,
    batch: int,
    windows: int,
    warmup: int,
    window: int,
    base: int,
    lr: float,
) -> dict:
    torch.manual_seed(0)
    net, backend = DepthPoseNet(), get_backend(backend_name)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    # B parallel streams (B = 1: online) over the same files, offset so the slices differ.
    streams = [iter(EventStream(files, window, passes=100)) for _ in range(batch)]
    for b, s in enumerate(streams):
        for _ in range(b * 3):
            next(s)
    timer = SplitTimer()
    for i in range(warmup + windows):
        items = [next(s) for s in streams]
        frames = torch.cat([it.batch.frames for it in items])
        K = torch.cat([it.batch.K for it in items])
        if batch == 1:
            events = items[0].batch.windows[0]
            if items[0].first:
                net.reset()
        else:
            parts = [it.batch.windows[0] for it in items]
            events = EventBatch(
                xy=torch.cat([p.xy for p in parts]),
                z=torch.cat([p.z for p in parts]),
                bin=torch.cat([p.bin for p in parts]),
                p=torch.cat([p.p for p in parts]),
                batch=torch.cat([torch.full_like(p.batch, b) for b, p in enumerate(parts)]),
                B=batch,
                T=window,
            )
            if i % 10 == 0:
                net.reset()
        _learning_step(net, opt, frames, K, events, backend, base, 0.05, 1.0, timer)
    per_part, total = timer.stats(skip=warmup), timer.total(skip=warmup)
    h, w = frames.shape[-2:]
    return {
        "mode": "online" if batch == 1 else "offline",
        "backend": backend_name,
        "batch": batch,
        "height": h,
        "width": w,
        "window": window,
        "windows": windows,
        "threads": torch.get_num_threads(),
        "bins_per_s": window * batch * windows / (total.total_ms / 1e3),
        "windows_per_s": batch * windows / (total.total_ms / 1e3),
        "latency_ms_median": total.median_ms,
        "latency_ms_p95": total.percentile_ms(95),
        "forward_ms_median": per_part["forward"].median_ms,
        "loss_step_ms_median": per_part["loss_step"].median_ms,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("outputs/bench_online.csv"))
    ap.add_argument("--dataset", type=Path, default=DEFAULT_DATASET, help="dataset config YAML (synthetic)")
    ap.add_argument("--cache-root", default="data_cache")
    ap.add_argument("--sequences", type=int, default=2)
    ap.add_argument("--backends", nargs="+", default=["kernel", "batched"])
    ap.add_argument("--offline-batch", type=int, default=4)
    ap.add_argument("--windows", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--window", type=int, default=10)
    ap.add_argument("--base", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    files = _dataset_files(args.dataset, args.cache_root, args.sequences)
    rows = []
    for name in args.backends:
        for batch, lr in ((1, 1e-5), (args.offline_batch, 1e-4)):
            row = bench(files, name, batch, args.windows, args.warmup, args.window, args.base, lr)
            print({k: round(v, 2) if isinstance(v, float) else v for k, v in row.items()}, flush=True)
            rows.append(row)
    write_table(rows, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
