"""What one closed-loop flight leaves: its trajectory, interventions and events, and its sequence file.

A flight of n bins is written in the project's sequence format (docs/design.md §9.1), so it replays
through the datamodule and ``evdepth-eval``: all events, the bin index over them, K, GT z-depth [m] and
camera-to-world poses at the n + 1 bin edges and the relative poses (edge j + 1 -> edge j, §5). GT flow
is not written (optional in the format).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import evdepth
from evdepth.data.format import write_sequence
from evdepth.events.sequence import Sequence
from evdepth.events.types import BinIndex, Events
from evdepth.sim.rigid import pose_vectors, relative_poses

#: How an autonomous segment ended.
ENDED_BY_INTERVENTION = "intervention"
ENDED_BY_END = "end_of_flight"


@dataclass(frozen=True)
class Segment:
    """An autonomous stretch: ``distance`` [m] flown, from ``t_start`` to ``t_end`` [s], ended by
    ``ended_by`` (an intervention at ``xy`` (2,) [m] of class ``cause``, one of
    :data:`evdepth.fly.pilot.CAUSES`; or the end of the flight, ``cause`` empty)."""

    distance: float
    t_start: float
    t_end: float
    ended_by: str
    xy: tuple[float, float]
    cause: str = ""


@dataclass(frozen=True)
class DepthCheck:
    """The network's depth against the GT at the end of one bin, over the pixels with GT depth.

    Attributes:
        bin: the bin index j.
        scale: the per-frame median scale ``median(gt) / median(pred)`` of the raw network depth.
        abs_rel: mean |s pred − gt| / gt with the per-frame median scale s (docs/design.md §8).
        abs_rel_flown: the same with the flight's fixed ``depth_scale`` (the depth the controller used).
        abs_rel_constant: the same for a constant prediction (the baseline of docs/design.md §8).
    """

    bin: int
    scale: float
    abs_rel: float
    abs_rel_flown: float
    abs_rel_constant: float


@dataclass
class FlightRecord:
    """One flight (n bins).

    Attributes:
        mode, seed: the flight mode and the arena seed.
        t_edges: (n + 1,) bin edges [s]; xy: (n + 1, 2) positions [m] and heading (n + 1,) [rad] at the
            edges; piloted: (n,) whether the safety pilot flew bin j; command: (n,) the controller's
            right-positive yaw-rate command ψ̇ [rad/s] computed at the end of bin j (applied in bin j + 1).
        segments: the autonomous segments in order; collisions: entries into contact (clearance < drone
            radius); min_clearance: the smallest clearance of the flight [m].
        events, depth, cam_pose: per bin the events, (n + 1, H, W) GT z-depth [m] and (n + 1, 4, 4)
            camera-to-world poses at the edges (only kept when the flight is to be written).
        learning_steps: online learning steps taken.
        depth_checks: the network's depth against the GT every ``check_every`` bins
            (:class:`DepthCheck`; empty in mode ``gt``).
    """

    mode: str
    seed: int
    t_edges: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    piloted: np.ndarray
    command: np.ndarray
    segments: list[Segment]
    collisions: int
    min_clearance: float
    learning_steps: int = 0
    depth_checks: list[DepthCheck] = field(default_factory=list)
    events: list[Events] = field(default_factory=list)
    depth: np.ndarray | None = None
    cam_pose: np.ndarray | None = None

    @property
    def interventions(self) -> list[Segment]:
        """The segments that ended in an intervention."""
        return [s for s in self.segments if s.ended_by == ENDED_BY_INTERVENTION]

    @property
    def autonomous_distance(self) -> float:
        """Distance [m] flown without the pilot."""
        return float(sum(s.distance for s in self.segments))

    def to_sequence(self, K: np.ndarray, height: int, width: int, attrs: dict) -> Sequence:
        """The flight as a :class:`Sequence` (module docstring); needs the events, depth and poses."""
        counts = np.array([len(ev) for ev in self.events], dtype=np.int64)
        offsets = np.concatenate([[0], np.cumsum(counts)])
        events = Events.concatenate(self.events) if self.events else Events.empty()
        rel = relative_poses(self.cam_pose)
        return Sequence(
            events=events,
            bins=BinIndex(offsets=offsets, t_edges=self.t_edges.astype(np.float64)),
            K=K,
            height=height,
            width=width,
            depth=self.depth.astype(np.float32),
            cam_pose=self.cam_pose.astype(np.float64),
            rel_pose=pose_vectors(rel).astype(np.float32).reshape(len(rel), 6),
            attrs={
                "source": "evdepth-fly",
                "mode": self.mode,
                "seed": int(self.seed),
                "evdepth_version": evdepth.__version__,
                "interventions": len(self.interventions),
                "collisions": int(self.collisions),
                **attrs,
            },
        )

    def write(
        self,
        path: str | os.PathLike,
        K: np.ndarray,
        height: int,
        width: int,
        attrs: dict,
        compression: str | None = None,
    ) -> Path:
        """Write the flight's sequence file to ``path`` (atomically, :func:`write_sequence`)."""
        return write_sequence(path, self.to_sequence(K, height, width, attrs), compression=compression)
