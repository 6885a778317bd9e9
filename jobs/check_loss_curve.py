"""The learning step's optimisations do not change training: the loss curve of the first N online learning
steps with the default network path equals that of the unmodified reference path within float tolerance.

Both runs start from the same weights (seed), read the same stream and take the online schedule's step
(:func:`bench_online.learning_step`: T forwards, CM + λ·geo loss, backward, clip, Adam); the reference is
``--reference`` (default ``per_bin``: T single-bin forwards in NCHW, ``DepthPoseNet(batch_over_time=False,
channels_last=False)``) with PyTorch's default Adam, the candidate ``--candidate`` (default ``default``, the
default path) with the schedules' default Adam (``schedule.fused_adam``: the fused kernel). Writes
``<out>.csv`` (step, the runs' total losses, the relative differences from the reference) and ``<out>.png``
(the curves and the differences).

Float tolerance, measured: two more runs, the **controls**, are the reference path with its loss scaled
by ``1 + 2**-20`` and by ``1 - 2**-20`` before the backward — perturbations of the gradients at the level of
float rounding, to which Adam is otherwise invariant. Adam's first steps normalise every gradient component,
so rounding-level differences in near-zero components grow into parameter differences of about one learning
rate; the controls' divergence from the reference is the scale of "equal within float tolerance" for this
stream. One control alone is a single draw of a chaotic growth: the two differed by a factor of about 3
in one run (4.5e-4 and 1.5e-3 over 50 steps at 128x160), so the scale is the larger of the two. The check
passes when the candidate's largest relative difference of the total loss is within ``--rtol`` or within
``--control-factor`` times the controls'.

    python jobs/check_loss_curve.py                      # 50 steps at 128x160, kernel backend
    python jobs/check_loss_curve.py --steps 50 --rtol 1e-4 --backend batched

Exit status 0 when the check passes, 1 otherwise.
"""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import torch  # noqa: E402
from bench_online import DEFAULT_DATASET, GEO_WEIGHT, REPO, VARIANTS, Contender, dataset_files  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=REPO / "outputs" / "check_loss_curve")
    ap.add_argument("--dataset", type=Path, default=DEFAULT_DATASET)
    ap.add_argument("--cache-root", default=str(REPO / ".cache" / "evdepth" / "bench_data"))
    ap.add_argument("--height", type=int, default=128)
    ap.add_argument("--width", type=int, default=160)
    ap.add_argument("--backend", default="kernel")
    ap.add_argument("--reference", default="per_bin", choices=list(VARIANTS))
    ap.add_argument("--candidate", default="default", choices=list(VARIANTS))
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--lr", type=float, default=1e-5, help="the online schedule's learning rate")
    ap.add_argument("--rtol", type=float, default=1e-4, help="relative tolerance of the total loss per step")
    ap.add_argument("--control-factor", type=float, default=3.0, help="or this many times the controls'")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    files = dataset_files(args.dataset, args.cache_root, 2, args.height, args.width)
    make = functools.partial(Contender, args.backend, batch=1, lr=args.lr, files=files, window=10, base=5)
    reference, candidate = make(args.reference, fused_adam=False), make(args.candidate)
    control = make(args.reference, fused_adam=False, loss_scale=1.0 + 2.0**-20)
    control_minus = make(args.reference, fused_adam=False, loss_scale=1.0 - 2.0**-20)
    rows = []
    for step in range(args.steps):
        totals = [
            cm + GEO_WEIGHT * geo
            for cm, geo in (run.step() for run in (reference, candidate, control, control_minus))
        ]
        ref, cand, ctrl, ctrl_minus = totals
        rows.append(
            {
                "step": step,
                "reference_total": ref,
                "candidate_total": cand,
                "control_total": ctrl,
                "control_minus_total": ctrl_minus,
                "candidate_rel_diff": abs(cand - ref) / max(abs(ref), 1e-30),
                "control_rel_diff": abs(ctrl - ref) / max(abs(ref), 1e-30),
                "control_minus_rel_diff": abs(ctrl_minus - ref) / max(abs(ref), 1e-30),
            }
        )
    from evdepth.bench.table import write_table

    worst = max(r["candidate_rel_diff"] for r in rows)
    control = max(max(r["control_rel_diff"], r["control_minus_rel_diff"]) for r in rows)
    csv_path = write_table(rows, args.out.with_suffix(".csv"))
    title = f"{args.reference} (reference) vs {args.candidate} (candidate), {args.backend}, "
    title += f"{args.height}x{args.width}"
    png_path = plot(rows, args.out.with_suffix(".png"), title)
    passed = worst <= args.rtol or worst <= args.control_factor * control
    print(
        f"{'PASS' if passed else 'FAIL'}: over {args.steps} steps the largest relative difference of the "
        f"total loss is {worst:.3g} for the candidate and {control:.3g} for the rounding-level controls "
        f"(rtol {args.rtol:g}, control factor {args.control_factor:g}); wrote {csv_path} and {png_path}"
    )
    return 0 if passed else 1


def plot(rows: list[dict], path: Path, title: str) -> Path:
    from matplotlib.figure import Figure

    from evdepth.viz import save_figure

    fig = Figure(figsize=(9, 3.8), layout="constrained")
    curves, diffs = fig.subplots(1, 2)
    steps = [r["step"] for r in rows]
    styles = (("reference_total", "-"), ("candidate_total", "--"), ("control_total", ":"))
    for key, style in (*styles, ("control_minus_total", "-.")):
        curves.plot(steps, [r[key] for r in rows], style, label=key.removesuffix("_total"))
    curves.set_xlabel("learning step")
    curves.set_ylabel("loss (CM + λ·geo)")
    curves.legend(fontsize=8)
    for key, label in (
        ("candidate_rel_diff", "candidate"),
        ("control_rel_diff", "control (loss × (1 + 2⁻²⁰))"),
        ("control_minus_rel_diff", "control (loss × (1 − 2⁻²⁰))"),
    ):
        diffs.semilogy(steps, [max(r[key], 1e-12) for r in rows], ".-", label=label)
    diffs.set_xlabel("learning step")
    diffs.set_ylabel("relative difference from the reference (floor 1e-12)")
    diffs.legend(fontsize=8)
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, path)


if __name__ == "__main__":
    sys.exit(main())
