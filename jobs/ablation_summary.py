"""Summarise a sweep: one CSV row per child run of its MLflow parent run (swept params, held-out metrics,
wall time), and optionally the per-step history of one metric of every child (long format).

python jobs/ablation_summary.py multirun/ablation_geo/<date> --out multirun/ablation_geo/<date>/summary.csv \
    --history multirun/ablation_geo/<date>/train_loss.csv
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from mlflow.tracking import MlflowClient

from evdepth.atomic import write_csv_rows
from evdepth.tracking.sweep import PARENT_FILE

METRICS = (
    "test/abs_rel",
    "test_baseline/abs_rel",
    "test/mae_10_dense",
    "test/mae_30_dense",
    "test_baseline/mae_30_dense",
    "test/rsat",
    "test/cm_loss",
    "val/rsat",
    "train/loss",
    "train/windows_per_s",
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sweep_dir", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--history", type=Path, help="also write every child's --metric per step to this CSV")
    ap.add_argument("--metric", default="train/loss", help="the metric of --history")
    args = ap.parse_args()
    record = json.loads((args.sweep_dir / PARENT_FILE).read_text())
    client = MlflowClient(record["tracking_uri"])
    children = client.search_runs(
        [record["experiment_id"]], filter_string=f"tags.mlflow.parentRunId = '{record['run_id']}'"
    )
    # The swept params are those whose values differ between the children.
    params = sorted(
        {k for r in children for k in r.data.params if len({c.data.params.get(k) for c in children}) > 1}
    )
    rows = []
    for r in children:
        end = r.info.end_time or r.info.start_time
        rows.append(
            {
                "run_id": r.info.run_id,
                "status": r.info.status,
                **{p: r.data.params.get(p) for p in params},
                **{m: r.data.metrics.get(m) for m in METRICS},
                "wall_s": (end - r.info.start_time) / 1e3,
            }
        )
    write_csv_rows(args.out, ["run_id", "status", *params, *METRICS, "wall_s"], rows)
    for row in rows:
        print(row)
    print(f"wrote {args.out}")
    if args.history is not None:
        history = [
            {
                "run_id": r.info.run_id,
                **{p: r.data.params.get(p) for p in params},
                "step": m.step,
                args.metric: m.value,
            }
            for r in children
            for m in sorted(client.get_metric_history(r.info.run_id, args.metric), key=lambda m: m.step)
        ]
        write_csv_rows(args.history, ["run_id", *params, "step", args.metric], history)
        print(f"wrote {args.history} ({len(history)} points)")


if __name__ == "__main__":
    main()
