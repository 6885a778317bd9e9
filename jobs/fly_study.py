"""Closed-loop flight study (the paper's Figures 5 left and 6): pre-train, then fly gt / pt / pt_ol / tfs.

1. Pre-training (skipped with --ckpt): ``evdepth-train experiment=fly_pretrain`` for --minutes, the main job's
   recipe on the flight world itself (the fly arena's obstacles, flown at 2-6 m/s, references 10 bins
   apart: the CM loss sees its depth better there than at the flight's 0.5 m/s), at the flight camera's size
   (128 x 160), in its own run folder; its ``last.ckpt`` is the network of pt and pt_ol, which then fly at
   0.5 m/s (the paper pre-trains on fast UZH-FPV flights and flies slowly in its own arena). The first
   study pre-trained on the street world (the main job), whose depth did not hold in the arena
   (docs/design.md §15).
2. Flights: ``evdepth-fly`` with --flights flights of --duration s per mode (one MLflow parent run in the
   experiment ``fly``, a child per mode), in --out/run_<time>.
3. The table: per mode the median distance between interventions with its quartiles, interventions,
   collisions, and the PT+OL / PT ratio; the goals (GT > PT+OL > PT > TFS, PT+OL >= 1.2 PT) are checked.

    python jobs/fly_study.py                                  # pre-train 30 min, then 20 x 30 s per mode
    python jobs/fly_study.py --ckpt outputs/.../checkpoints/last.ckpt --flights 10
    python jobs/fly_study.py --minutes 2 --flights 2 --duration 10   # a quick look
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

GOAL_RATIO = 1.2  # PT+OL / PT median distance between interventions (the goal; the paper ~1.3)
# Issue 29's goals: ratio -> the least value on the median distance between interventions, its bootstrap
# 95 % interval above 1 (GT / TFS: the value only); GT's interventions at walls or corners, at least.
RATIO_GOALS = {"gt/tfs": (3.0, False), "pt/tfs": (1.5, True), "pt_ol/pt": (1.2, True)}
GT_WALL_SHARE = 0.8
ORDER = ("gt", "pt_ol", "pt", "tfs")  # the expected ordering of the medians, best first


def pretrain(out: Path, minutes: int, overrides: list[str], experiment: str = "fly_pretrain") -> Path:
    """Pre-train (``experiment``: fly_pretrain, or fly_pretrain_hall in another world) at 128 x 160;
    returns the final checkpoint."""
    run_dir = out / "pretrain"
    cmd = [
        sys.executable,
        "-m",
        "evdepth.apps.train",
        f"experiment={experiment}",
        f"trainer.max_time=00:{minutes // 60:02d}:{minutes % 60:02d}:00",
        f"hydra.run.dir={run_dir}",
        *overrides,
    ]
    print(" ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)
    return run_dir / "checkpoints" / "last.ckpt"


def goal_lines(modes: dict) -> list[str]:
    """The goal checks of the issue from result.json's per-mode summaries: on the median distance between
    interventions (the goal's measure) and, as a check that does not drop the flights' unfinished last
    segments, on the distance flown per intervention."""
    lines = []
    for key, name in (("median_m", "median distance"), ("per_intervention_m", "m per intervention")):
        value = {m: modes[m][key] for m in ORDER if m in modes}
        # No intervention in a mode: no distance between interventions (None) and inf m per intervention.
        calm = [m for m, v in value.items() if v is None or not math.isfinite(v)]
        absent = [m for m in ORDER if m not in modes]
        if calm or absent:
            why = [f"{', '.join(calm)} without interventions"] if calm else []
            why += [f"{', '.join(absent)} not flown"] if absent else []
            lines.append(f"{name}: goals not checked ({'; '.join(why)})")
            continue
        ordered = all(value[a] > value[b] for a, b in zip(ORDER[:-1], ORDER[1:], strict=True))
        shown = ", ".join(f"{m} {v:.2f}" for m, v in value.items())
        lines.append(f"{name}: ordering GT > PT+OL > PT > TFS {'met' if ordered else 'NOT met'} ({shown})")
        ratio = value["pt_ol"] / value["pt"]
        verdict = "met" if ratio >= GOAL_RATIO else "NOT met"
        lines.append(f"{name}: PT+OL / PT = {ratio:.2f} (goal >= {GOAL_RATIO}): {verdict}")
    collisions = {m: modes[m]["collisions"] for m in modes}
    lines.append(f"collisions (must be 0): {collisions}")
    return lines


def ratio_goal_lines(result: dict) -> list[str]:
    """Issue 29's goals from result.json: the ratios of :data:`RATIO_GOALS` with their paired bootstrap
    intervals (both statistics shown, the goal on the median distance between interventions) and GT's
    share of wall and corner interventions."""
    lines = []
    ratios = result.get("ratios", {})
    for key, (least, interval_above_one) in RATIO_GOALS.items():
        if key not in ratios:
            lines.append(f"{key}: goal not checked (a mode not flown)")
            continue
        for name in ("median_m", "per_intervention_m"):
            v = ratios[key][name]
            if v["ratio"] is None or v["low"] is None:
                lines.append(f"{key} {name}: undefined (no interventions)")
                continue
            shown = f"{key} {name} = {v['ratio']:.2f} [{v['low']:.2f}, {v['high']:.2f}]"
            if name != "median_m":
                lines.append(shown)
                continue
            met = v["ratio"] >= least and (not interval_above_one or v["low"] > 1)
            need = f">= {least}" + (", interval above 1" if interval_above_one else "")
            lines.append(f"{shown} (goal {need}): {'met' if met else 'NOT met'}")
    gt = result["modes"].get("gt")
    if gt is not None and gt["interventions"]:
        share = (gt["at_wall"] + gt["at_corner"]) / gt["interventions"]
        verdict = "met" if share >= GT_WALL_SHARE else "NOT met"
        lines.append(
            f"GT interventions at walls or corners: {share:.0%} of {gt['interventions']} "
            f"(goal >= {GT_WALL_SHARE:.0%}): {verdict}"
        )
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("outputs/fly_study"))
    ap.add_argument("--ckpt", type=Path, default=None, help="skip pre-training: fly this checkpoint")
    ap.add_argument("--minutes", type=int, default=30, help="pre-training budget")
    ap.add_argument(
        "--pretrain",
        default="fly_pretrain",
        choices=("fly_pretrain", "fly_pretrain_hall"),
        help="pre-training experiment: the arena's own flight world, or the hall (another world)",
    )
    ap.add_argument("--flights", type=int, default=20, help="flights per mode")
    ap.add_argument("--duration", type=float, default=30.0, help="simulated seconds per flight")
    ap.add_argument("--train-overrides", nargs="*", default=[], help="further evdepth-train overrides")
    ap.add_argument("overrides", nargs="*", help="further evdepth-fly overrides")
    args = ap.parse_args()
    out = args.out.resolve() / f"run_{time.strftime('%Y-%m-%d_%H-%M-%S')}"
    ckpt = (
        args.ckpt.resolve() if args.ckpt else pretrain(out, args.minutes, args.train_overrides, args.pretrain)
    )
    fly_dir = out / "fly"
    cmd = [
        sys.executable,
        "-m",
        "evdepth.apps.fly",
        "experiment=fly_study",
        f"ckpt={ckpt}",
        f"flights={args.flights}",
        f"duration={args.duration}",
        f"hydra.run.dir={fly_dir}",
        *args.overrides,
    ]
    print(" ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)
    result = json.loads((fly_dir / "result.json").read_text())
    print(result["table"])
    print("\n".join(goal_lines(result["modes"]) + ratio_goal_lines(result)))
    print(f"outputs: {fly_dir} (interventions.csv, summary.csv, figures/)")


if __name__ == "__main__":
    main()
