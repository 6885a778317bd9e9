"""A training clip: L consecutive bins of one sequence with their count frames and optional GT."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evdepth.checks import check_array
from evdepth.errors import input_error
from evdepth.events.bin_time import MIN_EVENTS_PER_BIN, is_empty_bin
from evdepth.events.frames import count_frame
from evdepth.events.sequence import CLIP_GT_FIELDS, ClipGroundTruth, gt_specs, gt_values
from evdepth.events.types import Events

#: What ``make_clip`` accepts besides the events: the clip GT fields and the bin edge times.
CLIP_EXTRA_FIELDS = (*CLIP_GT_FIELDS, "t_edges")


@dataclass
class Clip(ClipGroundTruth):
    """L consecutive bins of one sequence, as read for training.

    Shapes (L = number of bins, H x W = sensor size in pixels); the GT fields (``depth``, ``rel_pose``,
    ``flow``, ``flow_bwd``, optional) are those of :class:`~evdepth.events.sequence.ClipGroundTruth`
    with n = L (docs/design.md §2 and §5):

    - ``events``: length-L list, the raw events of each bin (t in seconds, sorted);
    - ``frames`` (L, 2, H, W) float32: count frames (negative, positive); zero for empty bins;
    - ``K`` (3, 3) float64: pinhole intrinsics in pixels;
    - ``t_edges`` (L+1,) float64: bin edge times in seconds, non-decreasing (a bin has zero
      duration only if more events than the bin cap share one timestamp, see ``bin_events``).

    Construction checks shapes (naming the field) and casts arrays to the dtypes above.
    """

    events: list[Events]
    frames: np.ndarray
    K: np.ndarray
    height: int
    width: int
    t_edges: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("height", "width"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise input_error("clip", name, "a positive integer", value)
            setattr(self, name, int(value))
        self.events = list(self.events)
        if not self.events:
            raise input_error("clip", "events", "a list of at least one bin of Events", "an empty list")
        for j, ev in enumerate(self.events):
            if not isinstance(ev, Events):
                raise input_error("clip", f"events[{j}]", "an Events value", type(ev).__name__)
        L, H, W = len(self.events), self.height, self.width
        self.frames = check_array("clip", "frames", self.frames, (L, 2, H, W), np.float32)
        self.K = check_array("clip", "K", self.K, (3, 3), np.float64)
        if not np.all(np.isfinite(self.K)):
            raise input_error("clip", "K", "finite intrinsics", self.K.tolist())
        for spec in gt_specs(self):
            value = getattr(self, spec.name)
            if value is not None:
                shape = spec.shape(L, H, W)
                setattr(self, spec.name, check_array("clip", spec.name, value, shape, spec.dtype))
        if self.t_edges is not None:
            self.t_edges = check_array("clip", "t_edges", self.t_edges, (L + 1,), np.float64)
            if not np.all(np.diff(self.t_edges) >= 0):
                raise input_error("clip", "t_edges", "non-decreasing bin edge times", self.t_edges.tolist())

    @property
    def n_bins(self) -> int:
        """L, the number of bins."""
        return len(self.events)

    def copy_with(self, **changes: object) -> Clip:
        """A new clip with ``changes`` applied and every other array (events included) copied."""
        values: dict[str, object] = {
            "events": [Events(ev.t.copy(), ev.x.copy(), ev.y.copy(), ev.p.copy()) for ev in self.events],
            "frames": self.frames.copy(),
            "K": self.K.copy(),
            "height": self.height,
            "width": self.width,
            "t_edges": None if self.t_edges is None else self.t_edges.copy(),
        }
        values |= {name: value.copy() for name, value in gt_values(self).items()}
        return Clip(**(values | changes))


def _check_bin_events(j: int, ev: Events, previous_last: float | None, t_edges: np.ndarray | None) -> None:
    """The time checks of bin j of :func:`make_clip` (coordinates and polarity: :func:`count_frame`)."""
    source = f"make_clip: events[{j}]"
    if ev.check_times(source) == 0:
        return
    if previous_last is not None and ev.t[0] < previous_last:
        expected = f"times after the previous bin's last event t={previous_last!r}"
        raise input_error(source, "t", expected, ev.t[0])
    if t_edges is not None and (ev.t[0] < t_edges[j] or ev.t[-1] > t_edges[j + 1]):
        raise input_error(
            source,
            "t",
            f"times within t_edges [{t_edges[j]!r}, {t_edges[j + 1]!r}]",
            f"[{ev.t[0]!r}, {ev.t[-1]!r}]",
        )


def make_clip(
    events_per_bin: list[Events],
    K: np.ndarray,
    height: int,
    width: int,
    min_events: int = MIN_EVENTS_PER_BIN,
    *,
    check_events: bool = True,
    **gt: np.ndarray | None,
) -> Clip:
    """Build a :class:`Clip` from the raw events of L consecutive bins.

    Frames are :func:`~evdepth.events.frames.count_frame` of each bin, and zero for empty bins
    (:func:`~evdepth.events.bin_time.is_empty_bin` with ``min_events``). The events of empty bins are
    kept in ``Clip.events`` unchanged (consumers apply the same rule).

    Checks (``check_events``), naming the bin and field: every bin's timestamps are finite and sorted, bins
    follow one another in time (no event of bin j is later than an event of bin j+1) and, if ``t_edges`` is
    given, the events of bin j lie within [t_edges[j], t_edges[j+1]]. Events read from a sequence file were
    validated when the file was opened or written, so the clip reader turns these checks off. Polarity and
    coordinates are always checked by :func:`count_frame` (they index the frame).

    Args:
        events_per_bin: length-L list of the events of each bin.
        K: (3, 3) intrinsics.
        height, width: sensor size in pixels.
        min_events: empty-bin threshold (docs/design.md §2).
        check_events: run the time checks above.
        **gt: optional ground truth, any of ``depth``, ``rel_pose``, ``flow``, ``flow_bwd``,
            ``t_edges`` with the shapes of :class:`Clip`.
    """
    unknown = sorted(set(gt) - set(CLIP_EXTRA_FIELDS))
    if unknown:
        expected = f"one of {', '.join(CLIP_EXTRA_FIELDS)}"
        raise input_error("make_clip", unknown[0], expected, repr(unknown[0]))
    for name, value in (("height", height), ("width", width)):
        if int(value) != value or value < 1:
            raise input_error("make_clip", name, "a positive integer", value)
    events_per_bin = list(events_per_bin)
    frames = np.zeros((len(events_per_bin), 2, int(height), int(width)), dtype=np.float32)
    t_edges = gt.get("t_edges")
    t_edges = None if t_edges is None else np.asarray(t_edges, dtype=np.float64)
    if t_edges is not None and t_edges.shape != (len(events_per_bin) + 1,):
        raise input_error("make_clip", "t_edges", f"shape ({len(events_per_bin) + 1},)", t_edges.shape)
    previous_last: float | None = None
    for j, ev in enumerate(events_per_bin):
        if not isinstance(ev, Events):
            raise input_error("make_clip", f"events[{j}]", "an Events value", type(ev).__name__)
        if check_events:
            _check_bin_events(j, ev, previous_last, t_edges)
        if len(ev) == 0:
            continue
        previous_last = float(ev.t[-1])
        # Counting every bin also validates its polarity and coordinates, empty or not.
        frame = count_frame(ev.x, ev.y, ev.p, height, width, source=f"make_clip: events[{j}]")
        if not is_empty_bin(ev.t, min_events):
            frames[j] = frame
    return Clip(events=events_per_bin, frames=frames, K=K, height=height, width=width, **gt)
