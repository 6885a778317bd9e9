"""The learning step's optimisations do not change training: the loss curve of the first N online learning
steps with the default network path equals that of the unmodified reference path within float tolerance.

Both runs start from the same weights (seed), read the same stream and take the online schedule's step
(:func:`evdepth.train.step.learning_step`, through ``bench_online.Contender``: T forwards, CM + λ·geo loss,
backward, clip, Adam, with the schedules' default loss settings); the reference is
``--reference`` (default ``per_bin``: T single-bin forwards in NCHW, ``DepthPoseNet(batch_over_time=False,
channels_last=False)``) with PyTorch's default Adam and the shared CM loss of ``loss/cm.py``, the candidate
``--candidate`` (default ``default``, the default path) with the schedules' default Adam
(``schedule.fused_adam``: the fused kernel) and the backend's own CM loss (the kernel's compiled one). Writes
``<out>.csv`` (step, the runs' total losses, the relative differences from the reference) and ``<out>.png``
(the curves and the differences).

Float tolerance, measured: two more runs, the **controls**, are the reference path with its loss scaled
by ``1 + 2**-20`` and by ``1 - 2**-20`` before the backward — perturbations of the gradients at the level of
float rounding, to which Adam is otherwise invariant. Adam's first steps normalise every gradient component,
so rounding-level differences in near-zero components grow into parameter differences of about one learning
rate; the controls' divergence from the reference is the scale of "equal within float tolerance" for this
stream. One control alone is a single draw of a chaotic growth: the two differed by a factor of about 3
in one run (4.5e-4 and 1.5e-3 over 50 steps at 128x160), so the scale is the largest of the controls. A
uniform scale of the loss is a weak perturbation for Adam, which normalises it away up to the rounding of the
scaled gradients, so a third control runs the reference on one thread more: the same code, its convolutions'
and reductions' sums split in another order, the kind of rounding difference a changed code path makes.
The check passes when the candidate's largest relative difference of the total loss is within ``--rtol``
or within ``--control-factor`` times the controls'.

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
from bench_online import DEFAULT_DATASET, REPO, VARIANTS, Contender, dataset_files  # noqa: E402

#: The rounding-level controls: the reference with its loss scaled by 1 ± 2**-20, and run on one thread more.
CONTROLS = ("control", "control_minus", "control_threads")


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
    # The reference path: the reference network, PyTorch's default Adam and the shared CM loss.
    make_reference = functools.partial(make, args.reference, fused_adam=False, own_loss=False)
    reference, candidate = make_reference(), make(args.candidate)
    control = make_reference(loss_scale=1.0 + 2.0**-20)
    control_minus = make_reference(loss_scale=1.0 - 2.0**-20)
    control_threads = make_reference()
    runs = {"reference": reference, "candidate": candidate, "control": control}
    runs |= {"control_minus": control_minus, "control_threads": control_threads}
    rows = []
    for step in range(args.steps):
        totals = {}
        for name, run in runs.items():
            # The same code summed in another order: oneDNN's and OpenMP's reductions split by thread count.
            torch.set_num_threads(args.threads + 1 if name == "control_threads" else args.threads)
            cm, geo = run.step()
            totals[name] = cm + run.learning.geo_weight * geo
        ref = totals["reference"]
        row = {"step": step} | {f"{name}_total": value for name, value in totals.items()}
        for name in CONTROLS + ("candidate",):
            row[f"{name}_rel_diff"] = abs(totals[name] - ref) / max(abs(ref), 1e-30)
        rows.append(row)
    torch.set_num_threads(args.threads)
    from evdepth.bench.table import write_table

    worst = max(r["candidate_rel_diff"] for r in rows)
    control = max(r[f"{name}_rel_diff"] for r in rows for name in CONTROLS)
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
    for key, style in (*styles, ("control_minus_total", "-."), ("control_threads_total", ":")):
        curves.plot(steps, [r[key] for r in rows], style, label=key.removesuffix("_total"))
    curves.set_xlabel("learning step")
    curves.set_ylabel("loss (CM + λ·geo)")
    curves.legend(fontsize=8)
    for key, label in (
        ("candidate_rel_diff", "candidate"),
        ("control_rel_diff", "control (loss × (1 + 2⁻²⁰))"),
        ("control_minus_rel_diff", "control (loss × (1 − 2⁻²⁰))"),
        ("control_threads_rel_diff", "control (one thread more)"),
    ):
        diffs.semilogy(steps, [max(r[key], 1e-12) for r in rows], ".-", label=label)
    diffs.set_xlabel("learning step")
    diffs.set_ylabel("relative difference from the reference (floor 1e-12)")
    diffs.legend(fontsize=8)
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, path)


if __name__ == "__main__":
    sys.exit(main())
