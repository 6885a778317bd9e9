"""Where the time of one online learning step goes (docs/design.md §7, §12): the whole-pipeline view.

One learning step on a window of T bins, as the online schedule runs it (batch B, typically 1):

- ``net_forward``: the window's T recurrent forwards (``DepthPoseNet.forward_window``) with gradients;
- ``flow``: T flow maps from depth and pose (:func:`~evdepth.geometry.flow_from_depth_pose`);
- ``cm_loss``: the CM op of the chosen backend and the CM loss (docs/design.md §4), forward only;
- ``geo_loss``: the geometric consistency loss over the window's consecutive depth maps;
- ``backward``: ``(L_CM + λ·L_geo).backward()`` through loss, CM op, geometry and T network steps;
- ``optimizer``: gradient-norm clipping and one Adam step;
- ``step``: the whole step, timed on its own (not the sum of the parts, which add synchronisation).

The hidden state is detached at the start of every step (truncated BPTT, docs/design.md §6); the frames and
events are the same every step (their content does not change the cost).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from evdepth.backends import get_backend
from evdepth.bench.memory import peak_memory_increase_mb
from evdepth.bench.study_config import PipelineConfig, TimingPolicy
from evdepth.bench.synthetic_inputs import synthetic_cm_inputs
from evdepth.bench.timing import SplitTimer, TimingStats, synchronizer, time_phase
from evdepth.events.frames import count_frame
from evdepth.geometry import flow_from_depth_pose, make_intrinsics, window_geometric_consistency
from evdepth.loss import cm_loss
from evdepth.model import DepthPoseNet

PIPELINE_PHASES: tuple[str, ...] = (
    "net_forward",
    "flow",
    "cm_loss",
    "geo_loss",
    "backward",
    "optimizer",
    "step",
)

#: One sub-phase of a step: a name and a function advancing the step's shared state.
StepPart = tuple[str, Callable[[dict[str, Any]], None]]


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


def learning_step_parts(
    backend_name: str, events_per_bin: int, device: str, cfg: PipelineConfig
) -> tuple[list[StepPart], Callable[[], dict[str, Any]]]:
    """The sub-phases of one learning step and a function that starts a fresh step's state."""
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
    frames = _frames(inputs, cfg.height, cfg.width)
    focal = 0.75 * cfg.width if cfg.focal_px is None else cfg.focal_px
    K = torch.as_tensor(
        make_intrinsics(focal, focal, (cfg.width - 1) / 2, (cfg.height - 1) / 2),
        dtype=torch.float32,
        device=device,
    )
    torch.manual_seed(cfg.seed)
    net = DepthPoseNet().to(device)
    optimizer = torch.optim.Adam(net.parameters(), lr=cfg.lr, fused=cfg.fused_adam)
    backend = get_backend(backend_name, cfg.motion)
    e = inputs.events

    def start() -> dict[str, Any]:
        net.detach()
        optimizer.zero_grad(set_to_none=True)
        return {}

    def net_forward(s: dict[str, Any]) -> None:
        # The schedule's window forward (RecurrentSchedule.forward_window): (B, T, 1, H, W), (B, T, 6).
        s["depths"], s["poses"] = net.forward_window(frames.transpose(0, 1))

    def flow(s: dict[str, Any]) -> None:
        s["flows"] = flow_from_depth_pose(s["depths"], s["poses"], K)  # (B, T, 2, H, W)

    def cm(s: dict[str, Any]) -> None:
        s["cm"] = cm_loss(
            *backend.warp_splat(e.xy, e.z, e.bin, e.p, e.batch, s["flows"], cfg.base), backend=backend
        )

    def geo(s: dict[str, Any]) -> None:
        s["geo"] = window_geometric_consistency(s["depths"], s["poses"], K).loss

    def backward(s: dict[str, Any]) -> None:
        (s["cm"] + cfg.geo_weight * s["geo"]).backward()

    def step(_: dict[str, Any]) -> None:
        torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
        optimizer.step()

    parts = [
        ("net_forward", net_forward),
        ("flow", flow),
        ("cm_loss", cm),
        ("geo_loss", geo),
        ("backward", backward),
        ("optimizer", step),
    ]
    return parts, start


def time_learning_steps(
    parts: list[StepPart], start: Callable[[], dict[str, Any]], policy: TimingPolicy, device: str
) -> dict[str, TimingStats]:
    """Per-phase timing statistics (by phase name, ``step`` included)."""
    sync = synchronizer(device)

    def whole(state: dict[str, Any]) -> None:
        for _, fn in parts:
            fn(state)

    timer = SplitTimer(sync)

    def split(state: dict[str, Any]) -> None:
        for name, fn in parts:
            with timer.measure(name):
                fn(state)

    time_phase(split, start, policy, sync)  # its own summary is not reported: the parts include syncs
    stats = timer.stats(skip=policy.warmup)
    stats["step"] = time_phase(whole, start, policy, sync)
    return stats


def learning_step_memory(
    parts: list[StepPart], start: Callable[[], dict[str, Any]], device: str
) -> dict[str, float | None]:
    """Peak memory increase (MiB) of each sub-phase and of one whole step, after one untimed warm-up step."""
    state = start()
    for _, fn in parts:
        fn(state)  # first step: Adam state, lazy initialisation
    del state
    peaks: dict[str, float | None] = {}
    state = start()
    for name, fn in parts:
        peaks[name] = peak_memory_increase_mb(lambda fn=fn: fn(state), device)
    del state
    state = start()

    def whole() -> None:
        for _, fn in parts:
            fn(state)

    peaks["step"] = peak_memory_increase_mb(whole, device)
    return peaks
