"""How much does the CM loss know about depth? Ground-truth motion with and without depth structure.

Self-supervised depth from contrast maximization only sees depth through the translational part of the
flow. This job measures, on held-out sequences of a dataset with GT depth and pose, the CM loss of
DESIGN.md §4 (iterative warp, the given backend) for five flows of every window of T bins:

- ``zero``: no motion (the loss of the unwarped events);
- ``rotation_only``: GT rotation, no translation (what depth can never change);
- ``constant_depth``: GT pose with each depth map replaced by its median (depth structure removed);
- ``gt_depth_pose``: GT pose and GT depth through ``flow_from_depth_pose`` (what the network can reach);
- ``gt_flow``: the simulator's GT flow (equal to the previous up to float rounding).

``depth_share = (constant_depth - gt_depth_pose) / (zero - gt_depth_pose)`` is the part of the loss
reduction a perfect motion estimate gets that is owed to depth structure: the training signal for depth.
Alongside: the constant-depth AbsRel the evaluation compares against, and the translational share of the
mean flow magnitude.

Usage::

    python jobs/depth_observability.py                                 # default synthetic dataset
    python jobs/depth_observability.py dataset=synthetic_drone --out outputs/observability_drone.csv

Writes a CSV (``--out``): one row per window (file, start, the five losses, trans_share), and prints the
means and ``depth_share``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch


def _flows(gt: dict[str, np.ndarray], K: torch.Tensor) -> dict[str, torch.Tensor]:
    """The five flows (T, 2, H, W) [px/bin] of one window from its GT (see module docstring)."""
    from evdepth.geometry import flow_from_depth_pose

    depth = torch.as_tensor(gt["depth"][1:], dtype=torch.float64)[:, None]  # at edges start+1 .. stop
    pose = torch.as_tensor(gt["rel_pose"], dtype=torch.float64)
    median = depth.flatten(1).median(dim=1).values[:, None, None, None]
    rotation = pose.clone()
    rotation[:, 3:] = 0
    flows = {
        "zero": torch.zeros((depth.shape[0], 2, *depth.shape[2:]), dtype=torch.float64),
        "rotation_only": flow_from_depth_pose(depth, rotation, K),
        "constant_depth": flow_from_depth_pose(torch.ones_like(depth) * median, pose, K),
        "gt_depth_pose": flow_from_depth_pose(depth, pose, K),
    }
    if "flow" in gt:
        flows["gt_flow"] = torch.as_tensor(gt["flow"], dtype=torch.float64)
    return flows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of the evdepth-data config")
    parser.add_argument("--split", default="test", help="dataset split measured")
    parser.add_argument("--sequences", type=int, default=3, help="sequences of that split")
    parser.add_argument("--window", type=int, default=10, help="T, bins per loss window")
    parser.add_argument("--base", type=int, default=5, help="CM base (the training base of DESIGN §4)")
    parser.add_argument("--backend", default="kernel", help="CM backend: naive, batched or kernel")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("outputs/depth_observability.csv"))
    args = parser.parse_args()

    from hydra import compose, initialize_config_module

    from evdepth.atomic import write_csv_rows
    from evdepth.backends import get_backend
    from evdepth.data.cache import ensure_dataset
    from evdepth.data.format import SequenceFile
    from evdepth.eval.metrics import constant_depth_baseline
    from evdepth.events.batch import collate_events
    from evdepth.loss import cm_loss

    torch.set_num_threads(args.threads)
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        cfg = compose("data", overrides=args.overrides)
    # Only the measured sequences are generated (a sequence does not depend on the split sizes).
    cfg.dataset.splits = {split: args.sequences if split == args.split else 0 for split in cfg.dataset.splits}
    files = ensure_dataset(cfg.dataset, cfg.cache_root).files[args.split]
    backend = get_backend(args.backend, "iterative")
    rows, abs_rel = [], []
    for path in files:
        with SequenceFile(path) as sf:
            K = torch.as_tensor(sf.K, dtype=torch.float64)
            for start in range(0, sf.n_bins - args.window + 1, args.window):
                stop = start + args.window
                gt = sf.read_gt(start, stop)
                min_events = cfg.dataset.min_events_per_bin
                window = [sf.read_bins(start, stop)]
                events = collate_events(window, min_events=min_events, dtype=torch.float64)
                if len(events) == 0:
                    continue
                flows = _flows(gt, K)
                row = {"file": str(path), "start": start}
                for name, flow in flows.items():
                    iwe, iwt = backend.warp_splat(*events.cm_args(torch.float64), flow[None], args.base)
                    row[name] = float(cm_loss(iwe, iwt))
                translation = flows["gt_depth_pose"] - flows["rotation_only"]
                speed = flows["gt_depth_pose"].norm(dim=1).mean()
                row["trans_share"] = float(translation.norm(dim=1).mean() / speed)
                rows.append(row)
                abs_rel += [constant_depth_baseline(d.astype(np.float64))["abs_rel"] for d in gt["depth"][1:]]
    if not rows:
        raise SystemExit(f"no window with events in {len(files)} '{args.split}' sequences")
    write_csv_rows(args.out, list(rows[0]), rows)
    mean = {k: float(np.mean([r[k] for r in rows if k in r])) for k in rows[0] if k not in ("file", "start")}
    share = (mean["constant_depth"] - mean["gt_depth_pose"]) / (mean["zero"] - mean["gt_depth_pose"])
    print(f"{cfg.dataset.name}: {len(rows)} windows of {args.window} bins, base {args.base} -> {args.out}")
    for k, v in mean.items():
        print(f"  {k:15s} {v:.4f}")
    print(f"  depth_share     {share:.4f}   (loss reduction owed to depth structure)")
    print(f"  constant-depth AbsRel {np.mean(abs_rel):.4f}")


if __name__ == "__main__":
    main()
