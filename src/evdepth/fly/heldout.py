"""The held-out test flight of a study, and checkpoints of online learning scored on it (Figures 5 right, 7).

The paper saves checkpoints while learning in flight and scores each on "a test sequence recorded in the
same environment but with different placements for obstacles". Here the test flight is recorded once per
study (:func:`record_test_flight`): GT depth steers it, in the arena of ``heldout.seed`` (apart from the
study's seeds: another obstacle placement), for ``heldout.duration`` s, written as a sequence file. During
the learning modes (``pt_ol``, ``tfs``) :class:`CheckpointScorer` saves the network every ``heldout.every``
learning steps of the mode (counted over its flights, as the weights carry over), from step 0 (before any
learning) up to ``heldout.max_step``, and scores each checkpoint on the test flight with the project's
evaluation (:func:`evdepth.eval.evaluate.evaluate_sequences`, a frozen copy, hidden state from zero): MAE to
10 m (median-scaled per frame, dense) and RSAT, as a :class:`~evdepth.train.curves.CurvePoint` (its ``mae``
here to 10 m), plotted by :func:`plot_heldout_curves`. It also keeps the network's depth at
``heldout.figure_bins`` test bins for Figure 7 (:func:`plot_disparity_rows`), and scores how the
controller would steer on each checkpoint's depth at the flight's scale against GT's commands
(:mod:`evdepth.fly.steering`; :func:`plot_steering`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from matplotlib.figure import Figure
from torch import nn

from evdepth.atomic import atomic_path
from evdepth.checks import check_int, check_positive
from evdepth.data.format import SequenceFile
from evdepth.errors import input_error
from evdepth.eval.depth_metrics import cutoff_name, median_scale
from evdepth.eval.evaluate import evaluate_sequences
from evdepth.eval.protocol import EvalSettings
from evdepth.fly.controller import ControllerConfig, yaw_rate_command
from evdepth.fly.steering import SteeringAgreement, commands_of, steering_agreement
from evdepth.train.curves import CurvePoint
from evdepth.viz import save_figure

#: The MAE of the test flight's curve: dense, median-scaled, over the GT pixels up to 10 m (the paper's).
MAE_CUTOFF = 10.0
_MAE_KEY = f"mae_{cutoff_name(MAE_CUTOFF)}_dense"


@dataclass(frozen=True)
class HeldOutConfig:
    """The ``heldout`` block of ``conf/fly.yaml`` (module docstring).

    Attributes:
        enabled: record the test flight and score checkpoints (learning modes only).
        seed: arena seed of the test flight.
        duration: its length [s].
        every: learning steps between checkpoints; max_step: the last step scored.
        figure_bins: how many test bins Figure 7 shows (evenly spread over the flight past its first
            window).
        steering_min_rate: |ψ̇_GT| [rad/s] from which a test bin counts as a turn in the steering
            agreement's sign share (:mod:`evdepth.fly.steering`).
    """

    enabled: bool = True
    seed: int = 2000
    duration: float = 10.0
    every: int = 50
    max_step: int = 300
    figure_bins: int = 3
    steering_min_rate: float = 0.1

    def __post_init__(self) -> None:
        check_int("heldout.seed", "seed", self.seed, low=0)
        check_positive("heldout.duration", "duration", self.duration)
        check_int("heldout.every", "every", self.every, low=1)
        check_int("heldout.max_step", "max_step", self.max_step, low=0)
        check_int("heldout.figure_bins", "figure_bins", self.figure_bins, low=1)
        check_positive("heldout.steering_min_rate", "steering_min_rate", self.steering_min_rate)


@dataclass(frozen=True)
class CommandSeries:
    """The yaw commands [rad/s] (> 0: right) over the test flight: at its bin ``edges`` (N,), on GT's depth
    ``gt`` (N,) and on the checkpoint's depth as flown ``flown`` (N,)."""

    edges: np.ndarray
    gt: np.ndarray
    flown: np.ndarray


@dataclass
class ScoredCheckpoint:
    """One checkpoint's point on the curve, its depth [m, network scale] (H, W) at the figure's bins, and
    its steering: the agreement with GT's commands and the commands themselves."""

    point: CurvePoint
    depth: dict[int, np.ndarray] = field(default_factory=dict)
    steering: SteeringAgreement | None = None
    commands: CommandSeries | None = None


def figure_edges(n_bins: int, window: int, count: int) -> list[int]:
    """The bin edges (1 … n_bins) Figure 7 shows: ``count`` evenly spread past the first window."""
    first = min(window, n_bins)
    return sorted({int(round(e)) for e in np.linspace(first, n_bins, count)})


class CheckpointScorer:
    """Saves and scores one learning mode's checkpoints on the test flight ``file`` (module docstring).

    Args:
        file: the test flight's sequence file; backend: the CM backend of RSAT.
        settings: how the test flight is scored (the loss window and base the mode learns with, the flight's
            empty-bin threshold ``dataset.min_events_per_bin``).
        cfg: the ``heldout`` settings; ckpt_dir: where ``step_XXXXXX.pt`` (state dicts) go.
        controller, depth_scale: the flights' controller and network depth scale [m per unit]: the steering
            is scored on the depth as flown.
    """

    def __init__(
        self,
        file: str | os.PathLike,
        backend: object,
        settings: EvalSettings,
        cfg: HeldOutConfig,
        ckpt_dir: str | os.PathLike,
        controller: ControllerConfig,
        depth_scale: float,
    ) -> None:
        self.file, self.backend, self.cfg = Path(file), backend, cfg
        self.settings = settings
        window = settings.window
        self.ckpt_dir = Path(ckpt_dir)
        self.controller, self.depth_scale = controller, depth_scale
        with SequenceFile(self.file) as sf:
            self.n_bins = sf.n_bins
            # Past the first window, where the recurrent state has warmed up (as Figure 7's bins).
            self.command_edges = np.arange(min(window, self.n_bins), self.n_bins + 1)
            gt = sf.read_gt(0, self.n_bins, ("depth",))["depth"]
        self.gt_commands = commands_of(gt[self.command_edges], controller)
        self.edges = figure_edges(self.n_bins, window, cfg.figure_bins)
        self.scored: list[ScoredCheckpoint] = []

    def due(self, step: int) -> bool:
        """Whether the checkpoint at ``step`` (learning steps so far) is to be scored."""
        return step <= self.cfg.max_step and step % self.cfg.every == 0 and step not in self.steps

    @property
    def steps(self) -> list[int]:
        return [s.point.step for s in self.scored]

    def score(self, net: nn.Module, step: int) -> ScoredCheckpoint:
        """Save ``net``'s weights as the checkpoint of ``step`` and score them on the test flight."""
        path = self.ckpt_dir / f"step_{step:06d}.pt"
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            torch.save({k: v.detach().clone() for k, v in net.state_dict().items()}, tmp)
        depth: dict[int, np.ndarray] = {}
        commands: dict[int, float] = {}
        first_edge = int(self.command_edges[0])

        def keep(_k: int, edge: int, frame: np.ndarray) -> None:
            if edge in self.edges:
                depth[edge] = frame.astype(np.float32)
            if edge >= first_edge:
                commands[edge] = yaw_rate_command(self.depth_scale * frame, self.controller)

        result = evaluate_sequences(
            net, [self.file], self.backend, self.settings, on_depth=keep, progress=False
        )
        if "rsat" not in result.metrics:
            raise input_error(str(self.file), "events", "a test flight with events in its windows", "none")
        point = CurvePoint.from_result(step, result, str(path), _MAE_KEY)
        flown = np.array([commands[int(e)] for e in self.command_edges])
        steering = steering_agreement(flown, self.gt_commands, self.cfg.steering_min_rate)
        series = CommandSeries(self.command_edges, self.gt_commands, flown)
        scored = ScoredCheckpoint(point, depth, steering, series)
        self.scored.append(scored)
        return scored


def plot_heldout_curves(path: str | os.PathLike, curves: dict[str, Sequence[CurvePoint]], dpi: int) -> Path:
    """Figure 5 (right): MAE to :data:`MAE_CUTOFF` [m] and RSAT of each labelled mode's checkpoints on the
    test flight against learning steps, the constant depth's MAE dashed."""
    fig = Figure(figsize=(9.0, 3.4), layout="constrained")
    mae_ax, rsat_ax = fig.subplots(1, 2)
    for label, points in curves.items():
        steps = [p.step for p in points]
        mae_ax.plot(steps, [p.mae for p in points], marker="o", label=label)
        rsat_ax.plot(steps, [p.rsat for p in points], marker="o", label=label)
    baseline = next((pts[0].baseline_mae for pts in curves.values() if pts), None)
    if baseline is not None:
        mae_ax.axhline(baseline, color="gray", linestyle="--", label="constant depth")
    mae_ax.set_ylabel(f"MAE to {MAE_CUTOFF:g} m [m] (median-scaled)")
    rsat_ax.set_ylabel("RSAT (lower is sharper)")
    for ax in (mae_ax, rsat_ax):
        ax.set_xlabel("learning steps in flight")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("checkpoints on the held-out test flight")
    return save_figure(fig, path, dpi)


def plot_disparity_rows(
    path: str | os.PathLike,
    file: str | os.PathLike,
    rows: Sequence[tuple[str, dict[int, np.ndarray]]],
    dpi: int,
) -> Path:
    """Figure 7: per titled row (e.g. "PT+OL, step 0"), the network's disparity at the test bins, each frame
    median-scaled to the GT depth of its edge (so rows compare structure, not scale), below a GT row; one
    colour map and range [1/m] shared by every panel (0 to the GT's 99th percentile)."""
    with SequenceFile(file) as sf:
        edges = sorted(next(iter(rows))[1]) if rows else []
        gt = {e: sf.read_gt(e, e, ("depth",))["depth"][0].astype(np.float64) for e in edges}
    gt_disp = {e: np.where(g > 0, 1.0 / np.where(g > 0, g, 1.0), 0.0) for e, g in gt.items()}
    vmax = float(np.percentile(np.concatenate([d[d > 0] for d in gt_disp.values()]), 99)) if edges else 1.0
    all_rows = [("GT", gt_disp)]
    for title, depth in rows:
        shown = {}
        for e in edges:
            valid = (gt[e] > 0) & np.isfinite(depth[e]) & (depth[e] > 0)
            s = median_scale(depth[e], gt[e], valid) if np.any(valid) else 1.0
            shown[e] = np.where(depth[e] > 0, 1.0 / np.maximum(s * depth[e], 1e-6), 0.0)
        all_rows.append((title, shown))
    fig = Figure(figsize=(2.4 * max(len(edges), 1) + 0.8, 2.0 * len(all_rows)), layout="constrained")
    axes = fig.subplots(len(all_rows), max(len(edges), 1), squeeze=False)
    image = None
    for r, (title, disp) in enumerate(all_rows):
        for c, e in enumerate(edges):
            ax = axes[r, c]
            image = ax.imshow(disp[e], cmap="magma", vmin=0.0, vmax=vmax)
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(f"test bin {e}", fontsize=8)
        axes[r, 0].set_ylabel(title, fontsize=8)
    if image is not None:
        fig.colorbar(image, ax=axes, shrink=0.6, label="disparity 1/depth [1/m] (median-scaled)")
    return save_figure(fig, path, dpi)


def plot_steering(
    path: str | os.PathLike, scored: dict[str, Sequence[ScoredCheckpoint]], bin_duration: float, dpi: int
) -> Path:
    """How the controller would steer on each labelled mode's checkpoints over the test flight: left, the
    correlation with GT's commands and the share of GT's turns taken the same way against learning steps;
    right, the commands [rad/s] (> 0: right) against the flight's time (edges × ``bin_duration`` [s]): GT's
    and each mode's first and last checkpoint."""
    fig = Figure(figsize=(11.0, 3.6), layout="constrained")
    agree_ax, series_ax = fig.subplots(1, 2, width_ratios=(1, 1.6))
    first = next(iter(scored.values()))[0].commands
    series_ax.plot(first.edges * bin_duration, first.gt, color="black", linewidth=1.4, label="GT depth")
    for label, checkpoints in scored.items():
        steps = [c.point.step for c in checkpoints]
        line = agree_ax.plot(
            steps, [c.steering.correlation for c in checkpoints], marker="o", label=f"{label} r"
        )
        colour = line[0].get_color()
        agree_ax.plot(
            steps,
            [c.steering.sign_agreement for c in checkpoints],
            marker="s",
            linestyle="--",
            color=colour,
            label=f"{label} same turn",
        )
        for c, style in ((checkpoints[0], ":"), (checkpoints[-1], "-")):
            series_ax.plot(
                c.commands.edges * bin_duration,
                c.commands.flown,
                color=colour,
                linestyle=style,
                linewidth=0.9,
                label=f"{label}, step {c.point.step}",
            )
    agree_ax.axhline(0.0, color="gray", linewidth=0.8)
    agree_ax.set_xlabel("learning steps in flight")
    agree_ax.set_ylabel("agreement with GT's commands")
    series_ax.set_xlabel("test flight time [s]")
    series_ax.set_ylabel("yaw command [rad/s] (> 0: right)")
    for ax in (agree_ax, series_ax):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("what the controller would do on each checkpoint's depth (held-out test flight, as flown)")
    return save_figure(fig, path, dpi)
