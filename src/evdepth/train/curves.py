"""Held-out learning curves: depth error and RSAT against learning steps (the paper's Figure 5, right).

:class:`HeldOutCurve` (a Lightning callback of the online schedule) evaluates the network on held-out
sequence files every ``every`` windows — and at the start, before any learning — and saves a checkpoint
at each of these points; so every curve point is a checkpoint evaluated on the held-out data.
:class:`OfflineCurve` does the same for the offline schedule every ``every`` learning steps (optimizer
steps), without checkpoints of its own (``ModelCheckpoint`` keeps those). The curve is written as CSV and
plotted (PNG) with :func:`plot_curves`: AbsRel as a ratio to the constant-depth prediction, and RSAT.

The points gathered so far are the callback's state (saved in every checkpoint, point of that step
included), so a resumed run's curve covers every step since the start.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import lightning as L

from evdepth.atomic import atomic_path
from evdepth.eval.depth_metrics import DEFAULT_CUTOFFS, cutoff_name
from evdepth.eval.evaluate import EvalResult, evaluate_sequences
from evdepth.eval.protocol import EvalSettings
from evdepth.viz import save_figure

#: The MAE of the curve: dense, over the pixels with GT depth up to the largest cutoff (docs/design.md §8).
CURVE_MAE_CUTOFF = max(DEFAULT_CUTOFFS)
_CURVE_MAE_KEY = f"mae_{cutoff_name(CURVE_MAE_CUTOFF)}_dense"

#: The curve's panels (:class:`CurvePoint` fields and properties) and their axis labels.
CURVE_METRICS = {
    "abs_rel_ratio": "AbsRel / constant-depth AbsRel",
    "mae": f"depth MAE to {CURVE_MAE_CUTOFF} m [m] (median scaled)",
    "rsat": "RSAT (lower is sharper)",
}


@dataclass
class CurvePoint:
    """One evaluation of a checkpoint: ``step`` = learning steps taken when it was taken.

    ``mae`` / ``baseline_mae`` [m]: the dense MAE up to ``CURVE_MAE_CUTOFF`` of the network and of the
    constant-depth prediction (NaN in points saved before they were recorded). The depth figures
    (``abs_rel``, ``baseline_abs_rel``, ``mae``, ``baseline_mae``) are NaN where the held-out files have no
    GT depth (e.g. UZH-FPV, poses only); ``rsat`` and ``cm_loss`` need none.
    """

    step: int
    abs_rel: float
    rsat: float
    cm_loss: float
    baseline_abs_rel: float
    checkpoint: str
    mae: float = float("nan")
    baseline_mae: float = float("nan")

    @classmethod
    def from_result(cls, step: int, result: EvalResult, checkpoint: str, mae_key: str) -> CurvePoint:
        """The point of an evaluation ``result`` of the checkpoint ``checkpoint`` after ``step`` learning
        steps; ``mae_key``: the result's metric the point's MAE is (e.g. ``mae_30_dense``). Held-out files
        without GT depth (UZH-FPV: poses only) give motion figures only: NaN depth."""
        nan = float("nan")
        return cls(
            step=step,
            abs_rel=result.metrics.get("abs_rel", nan),
            rsat=result.metrics["rsat"],
            cm_loss=result.metrics["cm_loss"],
            baseline_abs_rel=result.baseline.get("abs_rel", nan),
            checkpoint=checkpoint,
            mae=result.metrics.get(mae_key, nan),
            baseline_mae=result.baseline.get(mae_key, nan),
        )

    @property
    def abs_rel_ratio(self) -> float:
        """AbsRel relative to the constant-depth prediction's (< 1: better than no depth structure)."""
        return self.abs_rel / self.baseline_abs_rel if self.baseline_abs_rel > 0 else float("nan")


def write_curve_csv(points: Sequence[CurvePoint], path: str | os.PathLike, label: str | None = None) -> Path:
    """Write the points as CSV (one row per point; ``label`` column if given), atomically."""
    path = Path(path)
    names = ([] if label is None else ["label"]) + [f.name for f in fields(CurvePoint)]
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=names)
        writer.writeheader()
        for p in points:
            writer.writerow(({} if label is None else {"label": label}) | asdict(p))
    return path


def plot_curves(curves: Mapping[str, Sequence[CurvePoint]], path: str | os.PathLike, title: str = "") -> Path:
    """Plot AbsRel and RSAT against learning steps for each labelled curve into a PNG, atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(CURVE_METRICS), figsize=(5 * len(CURVE_METRICS), 3.6), squeeze=False)
    for ax, (key, ylabel) in zip(axes[0], CURVE_METRICS.items(), strict=True):
        for label, points in curves.items():
            ax.plot([p.step for p in points], [getattr(p, key) for p in points], marker="o", label=label)
        if key == "mae":
            baselines = [p.baseline_mae for pts in curves.values() for p in pts[:1]]
            if baselines:
                ax.axhline(baselines[0], color="gray", linestyle="--", label="constant depth")
        if key == "abs_rel_ratio":
            ax.axhline(1.0, color="gray", linestyle="--", label="constant depth")
        ax.set_xlabel("learning steps (windows)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend()
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)
    return Path(path)


class HeldOutCurve(L.Callback):
    """Checkpoint and evaluate the online net on held-out files every ``every`` windows (module docstring).

    Args:
        files: held-out sequence files.
        every: windows between evaluations (also the checkpoint interval K).
        ckpt_dir: where the curve's checkpoints ``window_XXXXXX.ckpt`` go.
        settings: how each point is scored (the held-out protocol's
            :meth:`~evdepth.eval.protocol.HeldOutProtocol.settings`: the loss window, bins per held-out file,
            the held-out dataset's empty-bin threshold; no images).
        on_point: called with each new point (e.g. to log it to MLflow).
    """

    def __init__(
        self,
        files: Sequence[str | os.PathLike],
        every: int,
        ckpt_dir: str | os.PathLike,
        settings: EvalSettings,
        on_point=None,
    ) -> None:
        self.files = [str(f) for f in files]
        self.every = int(every)
        self.ckpt_dir = Path(ckpt_dir)
        self.settings = settings
        self.on_point = on_point
        self.points: list[CurvePoint] = []

    def state_dict(self) -> dict[str, Any]:
        return {"points": [asdict(p) for p in self.points]}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.points = [CurvePoint(**p) for p in state_dict["points"]]

    def learning_steps(self, trainer: L.Trainer, module: L.LightningModule) -> int:
        """The curve's x axis: windows seen, one learning step each (the online schedule)."""
        return module.windows_seen

    def checkpoint_path(self, step: int) -> Path | None:
        """Where the point's checkpoint goes (None: no checkpoint)."""
        return self.ckpt_dir / f"window_{step:06d}.ckpt"

    def _evaluate(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        step = self.learning_steps(trainer, module)
        if self.points and self.points[-1].step == step:
            return
        ckpt = self.checkpoint_path(step)
        # Evaluate and log first, then checkpoint (its state holds this point): a run killed before the
        # checkpoint redoes the point from the previous one, and the duplicate log is dropped (no gap).
        result = evaluate_sequences(
            module.net, self.files, module.backend, self.settings, device=module.device, progress=False
        )
        point = CurvePoint.from_result(step, result, "" if ckpt is None else str(ckpt), _CURVE_MAE_KEY)
        self.points.append(point)
        if self.on_point is not None:
            self.on_point(point)
        if ckpt is not None:
            trainer.save_checkpoint(ckpt)

    def on_train_start(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        self._evaluate(trainer, module)

    def on_train_batch_end(self, trainer: L.Trainer, module: L.LightningModule, *args) -> None:
        step = self.learning_steps(trainer, module)
        # A batch may take several learning steps: evaluate once the step count has passed a multiple.
        if step // self.every > (self.points[-1].step // self.every if self.points else -1):
            self._evaluate(trainer, module)

    def on_train_end(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        self._evaluate(trainer, module)


class OfflineCurve(HeldOutCurve):
    """The offline schedule's held-out curve: every ``every`` learning steps (optimizer steps, several per
    batch of L / T windows), evaluated on held-out files, no checkpoints of its own."""

    def __init__(
        self,
        files: Sequence[str | os.PathLike],
        every: int,
        settings: EvalSettings,
        on_point=None,
    ) -> None:
        super().__init__(files, every, ckpt_dir=".", settings=settings, on_point=on_point)

    def learning_steps(self, trainer: L.Trainer, module: L.LightningModule) -> int:
        return int(trainer.global_step)

    def checkpoint_path(self, step: int) -> Path | None:
        return None
