"""How much does the CM loss know about depth? Ground-truth motion with and without depth structure.

Self-supervised depth from contrast maximization only sees depth through the translational part of the
flow. This job measures, on held-out sequences of datasets with GT depth and pose, the CM loss of
docs/design.md §4 (iterative warp, the given backend) for five flows of every window of T bins:

- ``zero``: no motion (the loss of the unwarped events);
- ``rotation_only``: GT rotation, no translation (what depth can never change);
- ``constant_depth``: GT pose with each depth map replaced by its median (depth structure removed);
- ``gt_depth_pose``: GT pose and GT depth through ``flow_from_depth_pose`` (what the network can reach);
- ``gt_flow``: the simulator's GT flow (equal to the previous up to float rounding).

``depth_share = (constant_depth - gt_depth_pose) / (zero - gt_depth_pose)`` (of the means over windows) is
the part of the loss reduction a perfect motion estimate gets that is owed to depth structure: the
training signal for depth. Alongside: the constant-depth AbsRel the evaluation compares against, and the
translational share of the mean flow magnitude (``trans_share``).

Every dataset of ``--datasets`` (each replaces the ``dataset=`` override; the other overrides apply to
all) is measured at every base of ``--bases``. Only the measured split is generated, ``--sequences``
sequences of it, in the dataset cache (a sequence does not depend on the split sizes).

Usage::

    python jobs/depth_observability.py                                 # default synthetic dataset
    python jobs/depth_observability.py --datasets synthetic_flight synthetic_street --bases 5 10 \\
        --backend batched --out outputs/observability.csv
    python jobs/depth_observability.py --datasets synthetic_flight dataset.sim.forward_speed_min=2

Writes a CSV (``--out``): one row per dataset, base and window (file, start, the five losses,
trans_share, the window's constant-depth AbsRel); a summary CSV (``--summary``, default ``--out`` with
``_summary``): one row per dataset and base; and prints the summary as a table.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

FLOWS = ("zero", "rotation_only", "constant_depth", "gt_depth_pose", "gt_flow")
SUMMARY_FIELDS = (
    "dataset",
    "base",
    "windows",
    "depth_share",
    "constant_depth_abs_rel",
    "trans_share",
    *FLOWS,
)


def window_flows(
    depth: np.ndarray, rel_pose: np.ndarray, K: np.ndarray, gt_flow: np.ndarray | None = None
) -> dict[str, torch.Tensor]:
    """The flows (T, 2, H, W) float64 [px/bin] of one window (see the module docstring).

    Args:
        depth: (T + 1, H, W) GT depth [m] at the window's bin edges (docs/design.md §5 uses edges 1 .. T).
        rel_pose: (T, 6) GT relative pose of every bin (camera at edge j + 1 -> camera at edge j).
        K: (3, 3) intrinsics.
        gt_flow: optional (T, 2, H, W) simulator GT flow; gives the ``gt_flow`` entry.
    """
    from evdepth.geometry import flow_from_depth_pose

    K = torch.as_tensor(K, dtype=torch.float64)
    d = torch.as_tensor(depth[1:], dtype=torch.float64)[:, None]
    pose = torch.as_tensor(rel_pose, dtype=torch.float64)
    median = d.flatten(1).median(dim=1).values[:, None, None, None]
    rotation = pose.clone()
    rotation[:, 3:] = 0
    flows = {
        "zero": torch.zeros((d.shape[0], 2, *d.shape[2:]), dtype=torch.float64),
        "rotation_only": flow_from_depth_pose(d, rotation, K),
        "constant_depth": flow_from_depth_pose(torch.ones_like(d) * median, pose, K),
        "gt_depth_pose": flow_from_depth_pose(d, pose, K),
    }
    if gt_flow is not None:
        flows["gt_flow"] = torch.as_tensor(gt_flow, dtype=torch.float64)
    return flows


def window_losses(events, flows: dict[str, torch.Tensor], backend, base: int) -> dict[str, float]:
    """CM loss (docs/design.md §4) of the window's ``events`` (an EventBatch of one window) for every flow."""
    from evdepth.loss import cm_loss

    out = {}
    for name, flow in flows.items():
        iwe, iwt = backend.warp_splat(*events.cm_args(torch.float64), flow[None], base)
        out[name] = float(cm_loss(iwe, iwt, backend=backend))
    return out


def translational_share(flows: dict[str, torch.Tensor]) -> float:
    """Mean magnitude of the translational part of the GT flow over the mean GT flow magnitude."""
    translation = flows["gt_depth_pose"] - flows["rotation_only"]
    return float(translation.norm(dim=1).mean() / flows["gt_depth_pose"].norm(dim=1).mean())


def depth_share(mean: dict[str, float]) -> float:
    """(constant_depth - gt_depth_pose) / (zero - gt_depth_pose) of mean losses."""
    return (mean["constant_depth"] - mean["gt_depth_pose"]) / (mean["zero"] - mean["gt_depth_pose"])


def measure(dataset_cfg, cache_root: str, num_workers: int, args: argparse.Namespace) -> list[dict]:
    """One row per base and window of ``args.sequences`` sequences of ``args.split`` of one dataset."""
    from evdepth.backends import get_backend
    from evdepth.data.cache import ensure_dataset
    from evdepth.data.clips import read_clip
    from evdepth.data.format import SequenceFile
    from evdepth.eval.depth_metrics import constant_depth_baseline
    from evdepth.events.batch import collate_events

    dataset_cfg.splits = {split: args.sequences if split == args.split else 0 for split in dataset_cfg.splits}
    files = ensure_dataset(dataset_cfg, cache_root, num_workers=num_workers).files[args.split]
    backend = get_backend(args.backend, "iterative")
    rows = []
    for path in files:
        with SequenceFile(path) as sf:
            for start in range(0, sf.n_bins - args.window + 1, args.window):
                clip = read_clip(
                    sf,
                    start,
                    start + args.window,
                    gt_fields=("depth", "rel_pose", "flow"),
                    min_events=dataset_cfg.min_events_per_bin,
                )
                events = collate_events(
                    [clip.events], dtype=torch.float64, min_events=dataset_cfg.min_events_per_bin
                )
                if len(events) == 0:
                    continue
                flows = window_flows(clip.depth, clip.rel_pose, sf.K, clip.flow)
                abs_rel = np.mean(
                    [constant_depth_baseline(d.astype(np.float64))["abs_rel"] for d in clip.depth[1:]]
                )
                common = {
                    "file": str(path),
                    "start": start,
                    "trans_share": translational_share(flows),
                    "abs_rel": float(abs_rel),
                }
                for base in args.bases:
                    rows.append(
                        {
                            "dataset": dataset_cfg.name,
                            "base": base,
                            **common,
                            **window_losses(events, flows, backend, base),
                        }
                    )
    if not rows:
        raise SystemExit(f"{dataset_cfg.name}: no window with events in {len(files)} {args.split} sequences")
    return rows


def summarise(rows: list[dict]) -> list[dict]:
    """One row per (dataset, base): window count, depth share, AbsRel, trans_share and the mean losses."""
    out = []
    for key in dict.fromkeys((r["dataset"], r["base"]) for r in rows):
        group = [r for r in rows if (r["dataset"], r["base"]) == key]
        mean = {
            k: float(np.mean([r[k] for r in group]))
            for k in (*FLOWS, "trans_share", "abs_rel")
            if k in group[0]
        }
        out.append(
            {
                "dataset": key[0],
                "base": key[1],
                "windows": len(group),
                "depth_share": depth_share(mean),
                "constant_depth_abs_rel": mean["abs_rel"],
                "trans_share": mean["trans_share"],
                **{k: mean.get(k, float("nan")) for k in FLOWS},
            }
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of the evdepth-data config")
    parser.add_argument(
        "--datasets",
        nargs="+",
        default=[None],
        metavar="NAME",
        help="dataset configs measured (conf/dataset/NAME.yaml; default: the data config's)",
    )
    parser.add_argument("--bases", nargs="+", type=int, default=[5], help="CM bases (training uses 5)")
    parser.add_argument("--split", default="test", help="dataset split measured")
    parser.add_argument("--sequences", type=int, default=3, help="sequences of that split")
    parser.add_argument("--window", type=int, default=10, help="T, bins per loss window")
    parser.add_argument("--backend", default="kernel", help="CM backend: naive, batched or kernel")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("outputs/depth_observability.csv"))
    parser.add_argument("--summary", type=Path, default=None, help="summary CSV (default: OUT_summary.csv)")
    args = parser.parse_args()

    from hydra import compose, initialize_config_module

    from evdepth.atomic import write_csv_rows

    torch.set_num_threads(args.threads)
    rows = []
    for name in args.datasets:
        overrides = ([f"dataset={name}"] if name else []) + list(args.overrides)
        with initialize_config_module("evdepth.conf", version_base="1.3"):
            cfg = compose("data", overrides=overrides)
        rows += measure(cfg.dataset, cfg.cache_root, cfg.num_workers, args)
    write_csv_rows(args.out, list(rows[0]), rows)
    summary = summarise(rows)
    summary_path = args.summary or args.out.with_name(f"{args.out.stem}_summary{args.out.suffix}")
    write_csv_rows(summary_path, SUMMARY_FIELDS, summary)
    print(
        f"{args.split} split, {args.sequences} sequences, windows of {args.window} bins, "
        f"backend {args.backend} -> {args.out}, {summary_path}"
    )
    print(
        "| dataset | base | windows | depth share | constant-depth AbsRel | trans share | "
        + " | ".join(FLOWS)
        + " |"
    )
    print("|---" * (6 + len(FLOWS)) + "|")
    for s in summary:
        print(
            f"| {s['dataset']} | {s['base']} | {s['windows']} | {100 * s['depth_share']:.1f} % | "
            f"{s['constant_depth_abs_rel']:.3f} | {s['trans_share']:.3f} | "
            + " | ".join(f"{s[k]:.4f}" for k in FLOWS)
            + " |"
        )


if __name__ == "__main__":
    main()
