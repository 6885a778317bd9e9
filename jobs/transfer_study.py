"""Transfer study: pretrain offline on domain A, then online on domain B — PT vs PT+OL vs TFS.

Runs ``evdepth-train schedule=pretrain_online`` (one MLflow parent run; child runs pretrain, PT, PT+OL,
TFS) and copies the comparison plot (held-out AbsRel ratio to constant depth, MAE and RSAT of periodic
checkpoints vs learning steps: the paper's Figure 5, right) and the curves' CSV to --out.

    python jobs/transfer_study.py --out outputs/transfer        # street: noise -> blob textures
    python jobs/transfer_study.py --source synthetic --target synthetic_checker --minutes 8 --windows 400
"""

from __future__ import annotations

import argparse
import csv
import shutil
import subprocess
import sys
import time
from pathlib import Path

from evdepth.atomic import write_csv_rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("outputs/transfer"))
    ap.add_argument("--source", default="synthetic_street", help="dataset option of domain A (pretraining)")
    ap.add_argument("--target", default="synthetic_street_blobs", help="dataset option of domain B (stream)")
    ap.add_argument("--minutes", type=int, default=6, help="offline pretraining budget")
    ap.add_argument("--stream-sequences", type=int, default=6)
    ap.add_argument(
        "--passes", type=int, default=5, help="times the stream is played (6 x 10 windows x 5 = 300)"
    )
    ap.add_argument("--every", type=int, default=20, help="windows between held-out evaluations")
    ap.add_argument("--windows", type=int, default=300, help="learning steps of each online variant")
    ap.add_argument("overrides", nargs="*", help="further evdepth-train overrides")
    args = ap.parse_args()
    run_dir = args.out.resolve() / f"run_{time.strftime('%Y-%m-%d_%H-%M-%S')}"  # a new run folder each time
    cmd = [
        sys.executable,
        "-m",
        "evdepth.train",
        "experiment=main",
        "schedule=pretrain_online",
        f"dataset={args.source}",
        f"dataset@schedule.stream_dataset={args.target}",
        "dataset.splits.train=16",
        "dataset.splits.val=1",
        "dataset.splits.test=3",
        f"trainer.max_time=00:00:{args.minutes:02d}:00",
        f"schedule.stream.sequences={args.stream_sequences}",
        f"schedule.stream.passes={args.passes}",
        f"schedule.stream_dataset.splits.train={args.stream_sequences}",
        f"schedule.heldout.every={args.every}",
        f"schedule.stream.max_windows={args.windows}",
        "logger.experiment_name=transfer_study",
        f"logger.run_name=transfer-{args.source}-to-{args.target}",  # not experiment=main's "main"
        f"hydra.run.dir={run_dir}",
        *args.overrides,
    ]
    print(" ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)
    args.out.mkdir(parents=True, exist_ok=True)
    shutil.copy(run_dir / "transfer_curves.png", args.out / "transfer_curves.png")
    rows = []
    for path in sorted(run_dir.glob("curve_*.csv")):
        with open(path, newline="") as fh:
            rows += list(csv.DictReader(fh))
    write_csv_rows(args.out / "transfer_curves.csv", list(rows[0]), rows)
    print(f"wrote {args.out / 'transfer_curves.png'} and {args.out / 'transfer_curves.csv'}")


if __name__ == "__main__":
    main()
