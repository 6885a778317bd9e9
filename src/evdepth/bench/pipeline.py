"""Where the time of one online learning step goes (docs/design.md §7, §12): the whole-pipeline view.

One learning step on a window of T bins, the schedules' own (:func:`evdepth.train.step.learning_step`, batch
B, typically 1), with the loss settings of the ``bench.pipeline`` config, timed by its phase timer:

- ``net_forward``: the window's T recurrent forwards (``DepthPoseNet.forward_window``) with gradients;
- ``flow``: T flow maps from depth and pose (:func:`~evdepth.geometry.flow_from_depth_pose`);
- ``cm_loss``: the CM op of the chosen backend and the CM loss (docs/design.md §4), forward only;
- ``geo_loss``: the geometric consistency loss over the window's consecutive depth maps;
- ``backward``: zeroing the gradients and ``(L_CM + λ·L_geo).backward()`` through loss, CM op, geometry and T
  network steps;
- ``optimizer``: gradient-norm clipping, one Adam step and detaching the hidden state;
- ``step``: the whole step, timed on its own (not the sum of the parts, which add synchronisation).

The hidden state is detached at the end of every step (truncated BPTT, docs/design.md §6); the frames and
events are the same every step (their content does not change the cost).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from evdepth.backends import get_backend
from evdepth.bench.memory import MemoryPhases, peak_memory_increase_mb
from evdepth.bench.study_config import PipelineConfig, TimingPolicy
from evdepth.bench.synthetic_inputs import synthetic_cm_inputs
from evdepth.bench.timing import SplitTimer, TimingStats, synchronizer, time_phase
from evdepth.events.frames import count_frame
from evdepth.geometry import make_intrinsics
from evdepth.model import DepthPoseNet
from evdepth.phase_timer import NO_TIMER, PhaseTimer
from evdepth.train.step import VARIANTS, LearningConfig, learning_step

PIPELINE_PHASES: tuple[str, ...] = (
    "net_forward",
    "flow",
    "cm_loss",
    "geo_loss",
    "backward",
    "optimizer",
    "step",
)

#: One learning step on the case's fixed window, its phases timed by the given phase timer.
PipelineStep = Callable[[PhaseTimer], Any]


def _frames(inputs: Any, height: int, width: int) -> torch.Tensor:
    """(T, B, 2, H, W) count frames (negative, positive) of the real (inside) events of every bin."""
    e = inputs.events
    xy, p = e.xy.cpu().numpy(), e.p.cpu().numpy()
    bins, batch = e.bin.cpu().numpy(), e.batch.cpu().numpy()
    inside = (xy[:, 0] >= 0) & (xy[:, 1] >= 0)  # padding events sit at (-1, -1)
    frames = np.zeros((e.T, e.B, 2, height, width), dtype=np.float32)
    for i in range(e.T):
        for b in range(e.B):
            m = inside & (bins == i) & (batch == b)
            frames[i, b] = count_frame(xy[m, 0], xy[m, 1], p[m], height, width, source="pipeline frames")
    return torch.from_numpy(frames).to(e.xy.device)


def pipeline_learning(cfg: PipelineConfig) -> LearningConfig:
    """The learning settings of the pipeline's step, from the ``bench.pipeline`` config (errors name its
    keys)."""
    keys = ("lr", "grad_clip", "geo_weight", "geo_direction", "base", "fused_adam")
    return LearningConfig(
        lr=cfg.lr,
        grad_clip=cfg.grad_clip,
        geo_weight=cfg.geo_weight,
        window=cfg.num_bins,
        base=cfg.base,
        guard_weight=0.0,  # the paper's loss, as the speed study times it: no warp-out guard
        guard_rotation=None,
        guard_translation=None,
        geo_direction=cfg.geo_direction,
        variant=VARIANTS[0],
        fused_adam=cfg.fused_adam,
        sources={k: f"bench.pipeline.{k}" for k in keys} | {"window": "bench.pipeline.num_bins"},
    )


def pipeline_step(backend_name: str, events_per_bin: int, device: str, cfg: PipelineConfig) -> PipelineStep:
    """One learning step on the case's synthetic window (:func:`evdepth.train.step.learning_step`), to be
    called again and again."""
    learning = pipeline_learning(cfg)
    inputs = synthetic_cm_inputs(
        events_per_bin,
        batch_size=cfg.batch_size,
        num_bins=cfg.num_bins,
        height=cfg.height,
        width=cfg.width,
        base=cfg.base,
        padding_fraction=cfg.padding_fraction,
        seed=cfg.seed,
        device=device,
    )
    frames = _frames(inputs, cfg.height, cfg.width).transpose(0, 1)  # (B, T, 2, H, W)
    focal = 0.75 * cfg.width if cfg.focal_px is None else cfg.focal_px
    K = torch.as_tensor(
        make_intrinsics(focal, focal, (cfg.width - 1) / 2, (cfg.height - 1) / 2),
        dtype=torch.float32,
        device=device,
    ).expand(cfg.batch_size, 3, 3)
    torch.manual_seed(cfg.seed)
    net = DepthPoseNet().to(device)
    optimizer = torch.optim.Adam(net.parameters(), lr=learning.lr, fused=learning.fused_adam)
    backend = get_backend(backend_name, cfg.motion)

    def step(timer: PhaseTimer) -> None:
        learning_step(net, optimizer, backend, learning, frames, K, inputs.events, timer=timer)

    return step


def _fresh() -> None:
    """No state between steps: each one detaches the hidden state and zeroes the gradients itself."""
    return None


def time_learning_steps(step: PipelineStep, policy: TimingPolicy, device: str) -> dict[str, TimingStats]:
    """Per-phase timing statistics (by phase name, ``step`` included)."""
    sync = synchronizer(device)
    timer = SplitTimer(sync)
    time_phase(
        lambda _: step(timer), _fresh, policy, sync
    )  # its summary is not reported: the parts add syncs
    stats = timer.stats(skip=policy.warmup)
    stats["step"] = time_phase(lambda _: step(NO_TIMER), _fresh, policy, sync)
    return stats


def learning_step_memory(step: PipelineStep, device: str) -> dict[str, float | None]:
    """Peak memory increase (MiB) of each phase and of one whole step, after one untimed warm-up step."""
    step(NO_TIMER)  # first step: Adam state, lazy initialisation
    phases = MemoryPhases(device)
    step(phases)
    return phases.peaks | {"step": peak_memory_increase_mb(lambda: step(NO_TIMER), device)}
