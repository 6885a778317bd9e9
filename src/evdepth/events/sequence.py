"""A recorded or simulated event sequence, and the one declaration of its ground-truth fields.

Every container that carries ground truth — :class:`Sequence` (the simulator's output, what the HDF5
format stores), :class:`~evdepth.events.clip.Clip` (a training slice) and
:class:`~evdepth.data.datamodule.ClipBatch` (a stack of slices) — inherits its GT fields from
:class:`ClipGroundTruth` or :class:`GroundTruth` below, and every routine that reads, writes, checks,
slices, augments or collates GT iterates :func:`gt_specs` instead of naming the fields again.

This module sits in the bottom layer (``events``) so that both the simulator and the data layer use it
without an upward import (docs/design.md §1).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np

from evdepth.events.types import BinIndex, Events


@dataclass(frozen=True)
class GTSpec:
    """Layout of one ground-truth field of a sequence of n bins on an H x W sensor.

    Attributes:
        name: the field's name, in containers and in the file (``/gt/<name>``).
        dtype: storage dtype.
        per: ``"edge"``: one value per bin edge (leading axis n + 1); ``"bin"``: one per bin (n).
        item_shape: the shape of one value; ``"H"`` and ``"W"`` stand for the sensor size.
        doc: meaning, units and convention.
    """

    name: str
    dtype: type
    per: Literal["edge", "bin"]
    item_shape: tuple[int | str, ...]
    doc: str

    def shape(self, n_bins: int, height: int, width: int) -> tuple[int, ...]:
        """The full shape for n bins: (n + 1 or n, *item_shape) with H, W filled in."""
        size = {"H": height, "W": width}
        lead = n_bins + 1 if self.per == "edge" else n_bins
        return (lead, *(size.get(s, s) for s in self.item_shape))

    @property
    def is_map(self) -> bool:
        """Whether one value is an image (stored one chunk per frame, flipped by augmentations)."""
        return "W" in self.item_shape

    def stop(self, stop: int) -> int:
        """End of the slice of this field that covers bins ``[start, stop)``."""
        return stop + 1 if self.per == "edge" else stop


def _gt(dtype: type, per: Literal["edge", "bin"], item_shape: tuple[int | str, ...], doc: str) -> Any:
    """A GT dataclass field: optional (None = not available), its :class:`GTSpec` as metadata."""
    return field(default=None, metadata={"gt": (dtype, per, item_shape, doc)})


@dataclass(kw_only=True)
class ClipGroundTruth:
    """The ground truth a training clip can carry (all optional, None = not available; n bins).

    - ``depth`` (n + 1, H, W) float32: z-depth [m] at every bin edge, 0 = invalid;
    - ``rel_pose`` (n, 6) float32: per bin j, (axis-angle ω [rad], translation t [m]) of the rigid motion
      mapping a point in the camera frame at edge j + 1 into the camera frame at edge j;
    - ``flow`` (n, 2, H, W) float32: forward flow of bin j [px/bin], (u = x/column, v = y/row), the image
      displacement of a scene point from edge j to edge j + 1, on the pixel grid at edge j;
    - ``flow_bwd`` (n, 2, H, W) float32: backward flow of bin j [px/bin], from edge j + 1 to edge j, on the
      pixel grid at edge j + 1 (needed to time-reverse GT).

    In a :class:`~evdepth.data.datamodule.ClipBatch` the same fields are torch tensors with a leading
    batch axis.
    """

    depth: Any = _gt(np.float32, "edge", ("H", "W"), "z-depth [m] at every bin edge, 0 = invalid")
    rel_pose: Any = _gt(np.float32, "bin", (6,), "(axis-angle [rad], translation [m]), edge j+1 to j")
    flow: Any = _gt(np.float32, "bin", (2, "H", "W"), "forward flow [px/bin], on the grid of edge j")
    flow_bwd: Any = _gt(np.float32, "bin", (2, "H", "W"), "backward flow [px/bin], on the grid of edge j+1")


@dataclass(kw_only=True)
class GroundTruth(ClipGroundTruth):
    """All ground truth of a sequence: :class:`ClipGroundTruth` and the absolute camera poses.

    - ``cam_pose`` (n + 1, 4, 4) float64: camera-to-world transform at every bin edge (not part of clips:
      augmentations have no meaning for it and training does not use it).
    """

    cam_pose: Any = _gt(np.float64, "edge", (4, 4), "camera-to-world at every bin edge")


def gt_specs(container: type | object = GroundTruth) -> tuple[GTSpec, ...]:
    """The :class:`GTSpec` of every GT field of a container class or instance, in declaration order."""
    return tuple(GTSpec(f.name, *f.metadata["gt"]) for f in fields(container) if "gt" in f.metadata)


def gt_names(container: type | object = GroundTruth) -> tuple[str, ...]:
    """The names of the GT fields of a container class or instance."""
    return tuple(s.name for s in gt_specs(container))


def gt_values(container: object) -> dict[str, Any]:
    """The GT fields of ``container`` that are set (not None), by name."""
    values = {name: getattr(container, name) for name in gt_names(container)}
    return {k: v for k, v in values.items() if v is not None}


#: GT field names of a sequence (all) and of a training clip.
GT_FIELDS = gt_names(GroundTruth)
CLIP_GT_FIELDS = gt_names(ClipGroundTruth)
GT_SPECS = {s.name: s for s in gt_specs(GroundTruth)}


@dataclass
class Sequence(GroundTruth):
    """One event sequence with its bin index, calibration and optional ground truth (:class:`GroundTruth`).

    - ``events``: all events, time-sorted (conventions of :mod:`evdepth.events.types`);
    - ``bins``: the bin index over ``events`` (docs/design.md §2);
    - ``K`` (3, 3) float64: rectified pinhole intrinsics [px];
    - ``height``, ``width``: sensor size [px];
    - ``attrs``: provenance (source, generator config, seed, software version, ...), JSON-serialisable.
    """

    events: Events
    bins: BinIndex
    K: np.ndarray
    height: int
    width: int
    attrs: dict = field(default_factory=dict)

    @property
    def n_bins(self) -> int:
        return self.bins.n_bins
