"""Convert one :class:`~evdepth.data.sources.recording.Recording` into one sequence file, streaming.

:func:`convert_recording` reads the recording's events chunk by chunk (memory bounded by the chunk size
and the open bin, never the recording) and for each chunk:

1. checks it: equal lengths, finite timestamps that never go backwards (an error names the events file and
   the event's index in the stream), raw pixels on the sensor, polarity in {-1, +1};
2. keeps the events inside the span ``[t_start, t_end)`` (those before / after are counted);
3. rectifies each event through ``camera.raw_to_rect`` (a lookup of its raw pixel) and counts, and leaves out
   of the file, the events that rectify outside the output image (the format holds image coordinates
   only); the count is in the :class:`ConversionReport`, the file's provenance and the log;
4. appends the rest, with their raw pixels, to the file and bins them by time
   (:class:`~evdepth.data.sources.binner.StreamBinner`: uniform bins from ``t_start``, ``bin_cap``).

Then GT depth frames are written at their edge (``gt_timing``: the end of the bin whose span holds the
frame's timestamp, or the nearest edge; sparse ``/gt/depth``, ``/gt/depth_edges``, ``/gt/depth_times``;
frames come in time order, one in memory at a time; a frame outside the covered span is counted and
skipped; of frames at one edge the nearer is kept, i.e. the latest of the bin with ``bin_end``), and
GT poses are interpolated at the bin edges into ``/gt/cam_pose`` and the per-bin relative poses
``/gt/rel_pose`` (:mod:`evdepth.data.sources.poses`). The file is written atomically
(:class:`~evdepth.data.format.SequenceWriter`).
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

import evdepth
from evdepth.data.format import SequenceWriter
from evdepth.data.sources.binner import StreamBinner
from evdepth.data.sources.poses import edge_poses
from evdepth.data.sources.recording import DepthFrame, EventChunk, Recording
from evdepth.errors import input_error
from evdepth.events.frames import RawRemap

log = logging.getLogger(__name__)


@dataclass
class ConversionReport:
    """What one conversion read and wrote.

    Attributes:
        path: the sequence file written.
        events_read: events the recording yielded.
        events_before_span, events_after_span: of those, before ``t_start`` / at or after ``t_end``.
        events_outside: events in the span that rectify outside the output image (not in the file).
        events_written: events in the file.
        bins: bins in the file.
        depth_frames: GT depth frames written; ``depth_frames_outside``: frames outside the bins' span;
            ``depth_frames_superseded``: frames replaced by a nearer frame at the same edge.
        depth_offset_max: largest |frame time − edge time| [s] of the written frames (0 without depth).
        pose_edges_outside: bin edges outside the GT pose span (the nearest pose held), 0 without poses.
        seconds: wall time of the conversion [s]; ``events_per_second`` = events_read / seconds.
    """

    path: str
    events_read: int
    events_before_span: int
    events_after_span: int
    events_outside: int
    events_written: int
    bins: int
    depth_frames: int
    depth_frames_outside: int
    depth_frames_superseded: int
    depth_offset_max: float
    pose_edges_outside: int
    seconds: float
    events_per_second: float


class _ChunkChecker:
    """Checks of successive event chunks of one stream; indices are counted over the whole stream."""

    def __init__(self, rec: Recording) -> None:
        self.source = rec.events_source
        self.raw_width, self.raw_height = rec.camera.raw_width, rec.camera.raw_height
        self.seen = 0
        self.last_t = -np.inf

    def check(self, chunk: EventChunk) -> EventChunk:
        if not isinstance(chunk, EventChunk):
            raise input_error(
                self.source, "events", "EventChunk values from the reader", type(chunk).__name__
            )
        t = np.asarray(chunk.t, dtype=np.float64)
        n = t.shape[0] if t.ndim == 1 else -1
        x, y, p = np.asarray(chunk.x), np.asarray(chunk.y), np.asarray(chunk.p)
        for name, arr in (("t", t), ("x", x), ("y", y), ("p", p)):
            if arr.shape != (max(n, 0),) or n < 0:
                raise input_error(
                    self.source, f"events/{name}", "1-D arrays of one length per chunk", arr.shape
                )
        base = self.seen
        if n:
            bad = ~np.isfinite(t)
            if np.any(bad):
                i = int(np.argmax(bad))
                raise input_error(self.source, "t", "finite timestamps [s]", f"event {base + i}: t={t[i]!r}")
            back = np.diff(np.concatenate([[self.last_t], t])) < 0
            if np.any(back):
                i = int(np.argmax(back))
                previous = self.last_t if i == 0 else float(t[i - 1])
                raise input_error(
                    self.source,
                    "t",
                    "timestamps that never go backwards",
                    f"event {base + i}: t={float(t[i])!r} < previous t={previous!r}",
                )
            for name, arr, size in (("x", x, self.raw_width), ("y", y, self.raw_height)):
                if not np.issubdtype(arr.dtype, np.integer):
                    raise input_error(
                        self.source, name, "integer raw pixel coordinates", f"dtype {arr.dtype}"
                    )
                bad = (arr < 0) | (arr >= size)
                if np.any(bad):
                    i = int(np.argmax(bad))
                    raise input_error(
                        self.source,
                        name,
                        f"raw pixels on the {self.raw_width} x {self.raw_height} sensor, in [0, {size})",
                        f"event {base + i}: {name}={int(arr[i])}",
                    )
            bad = (p != 1) & (p != -1)
            if np.any(bad):
                i = int(np.argmax(bad))
                raise input_error(
                    self.source, "p", "polarity -1 or +1", f"event {base + i}: p={p[i].item()!r}"
                )
            self.last_t = float(t[-1])
        self.seen = base + max(n, 0)
        return EventChunk(t, x, y, p.astype(np.int8, copy=False))


#: Where a GT frame is scored (``dataset.gt_timing``): ``bin_end``, the end edge of the bin whose span
#: [start, end) holds its timestamp (the authors' readers); ``nearest_edge``, the bin edge nearest to it.
GT_TIMINGS = ("bin_end", "nearest_edge")
#: Defaults for configs without ``gt_timing`` / ``count_remap`` (this project's earlier behaviour).
DEFAULT_GT_TIMING = "nearest_edge"
DEFAULT_COUNT_REMAP = "bilinear"


def _nearest_edge(t_edges: np.ndarray, t: float) -> int:
    """Index of the bin edge nearest to ``t`` (the earlier one on a tie)."""
    k = int(np.searchsorted(t_edges, t, side="left"))
    if k == 0:
        return 0
    if k == t_edges.shape[0]:
        return k - 1
    return k - 1 if t - t_edges[k - 1] <= t_edges[k] - t else k


def _gt_edge(t_edges: np.ndarray, t: float, timing: str) -> int | None:
    """The edge GT at time ``t`` is scored at (:data:`GT_TIMINGS`); None when ``t`` is outside the bins."""
    if timing == "nearest_edge":
        return _nearest_edge(t_edges, t) if t_edges[0] <= t <= t_edges[-1] else None
    if not t_edges[0] <= t < t_edges[-1]:
        return None
    return int(np.searchsorted(t_edges, t, side="right"))  # bin k = [e_k, e_k+1) holds t: edge k + 1


def _write_depth(writer: SequenceWriter, rec: Recording, t_edges: np.ndarray, timing: str) -> dict:
    """Stream the recording's depth frames to their edges (``timing``: :data:`GT_TIMINGS`; one frame in
    memory at a time).

    Frames must come in time order, so frames competing for one edge are consecutive: the nearer one
    (the earlier on a tie; with ``bin_end`` the latest of the bin) is written, the others are counted as
    superseded.
    """
    stats = {
        "depth_frames": 0,
        "depth_frames_outside": 0,
        "depth_frames_superseded": 0,
        "depth_offset_max": 0.0,
    }
    if rec.depth is None:
        return stats
    shape = (rec.camera.height, rec.camera.width)
    pending: tuple[int, float, DepthFrame] | None = None
    last_t = -np.inf

    def flush(item: tuple[int, float, DepthFrame]) -> None:
        edge, offset, frame = item
        writer.write_depth(edge, frame.depth, float(frame.t))
        stats["depth_frames"] += 1
        stats["depth_offset_max"] = max(stats["depth_offset_max"], offset)

    for k, frame in enumerate(rec.depth()):
        t = float(frame.t)
        if not t >= last_t:
            raise input_error(
                rec.name,
                "depth",
                "GT depth frames in time order",
                f"frame {k}: t={t!r} < previous t={last_t!r}",
            )
        last_t = t
        if np.shape(frame.depth) != shape:
            raise input_error(
                rec.name, "depth", f"GT depth frames of shape {shape}", f"frame {k}: {np.shape(frame.depth)}"
            )
        edge = _gt_edge(t_edges, t, timing)
        if edge is None:
            stats["depth_frames_outside"] += 1
            continue
        offset = abs(t - float(t_edges[edge]))
        if pending is not None and pending[0] == edge:
            stats["depth_frames_superseded"] += 1
            if pending[1] <= offset:
                continue
        elif pending is not None:
            flush(pending)
        pending = (edge, offset, frame)
    if pending is not None:
        flush(pending)
    return stats


def convert_recording(
    rec: Recording,
    out_path: str | os.PathLike,
    *,
    bin_duration: float,
    bin_cap: int | None,
    compression: str | None = None,
    gt_timing: str = DEFAULT_GT_TIMING,
    count_remap: str = DEFAULT_COUNT_REMAP,
) -> ConversionReport:
    """Stream ``rec`` into the sequence file ``out_path`` (module docstring), atomically.

    Args:
        rec: the recording (its events are read once, in chunks).
        out_path: the ``.h5`` file to write.
        bin_duration: bin length [s].
        bin_cap: null or the maximum number of events per bin (:func:`~evdepth.events.binning.bin_events`).
        compression: of the file's arrays (:class:`~evdepth.data.format.SequenceWriter`).
        gt_timing: the edge each GT depth frame is written at (:data:`GT_TIMINGS`).
        count_remap: the interpolation of the count frames' remap (``nearest`` / ``bilinear``,
            :class:`~evdepth.events.frames.RawRemap`), recorded in the file.

    Returns:
        The :class:`ConversionReport` (also stored under ``conversion`` in the file's provenance).
    """
    started = time.perf_counter()
    out_path = Path(out_path)
    cam = rec.camera
    binner = StreamBinner(bin_duration, bin_cap, rec.t_start, rec.t_end, source=rec.events_source)
    checker = _ChunkChecker(rec)
    if gt_timing not in GT_TIMINGS:
        raise input_error("dataset.gt_timing", "gt_timing", f"one of {list(GT_TIMINGS)}", repr(gt_timing))
    remap = RawRemap(
        cam.rect_to_raw,
        cam.raw_height,
        cam.raw_width,
        cam.subsample,
        source=f"dataset.count_remap ({rec.name})",
        interpolation=count_remap,
    )
    before = after = outside = written = 0
    with SequenceWriter(out_path, cam.height, cam.width, cam.K, raw=remap, compression=compression) as writer:
        for raw_chunk in rec.events():
            chunk = checker.check(raw_chunk)
            a = int(np.searchsorted(chunk.t, rec.t_start, side="left"))
            b = int(np.searchsorted(chunk.t, rec.t_end, side="left"))
            before, after = before + a, after + len(chunk) - b
            if b <= a:
                continue
            t, xr, yr, p = chunk.t[a:b], chunk.x[a:b], chunk.y[a:b], chunk.p[a:b]
            rect = cam.raw_to_rect[yr, xr]
            x, y = rect[:, 0], rect[:, 1]
            inside = (x >= 0) & (x < cam.width) & (y >= 0) & (y < cam.height)  # NaN is outside
            n_in = int(np.count_nonzero(inside))
            outside += t.shape[0] - n_in
            if n_in == 0:
                continue
            if n_in < t.shape[0]:
                t, x, y, p, xr, yr = t[inside], x[inside], y[inside], p[inside], xr[inside], yr[inside]
            writer.append_events(t, x, y, p, xr, yr)
            binner.add(t)
            written += n_in
        if written == 0:
            raise input_error(
                rec.events_source,
                "events",
                f"events in [{rec.t_start!r}, {rec.t_end!r}) s that rectify into the image",
                f"none of {checker.seen} (outside the image: {outside})",
            )
        bins = binner.finish()
        if bins.n_bins == 0:
            raise input_error(
                rec.events_source,
                "t",
                f"events spanning at least a bin (dataset.bin_duration = {bin_duration!r} s)",
                f"{written} events in [{rec.t_start!r}, {rec.t_end!r}) s",
            )
        writer.set_bins(bins.offsets, bins.t_edges)
        depth_stats = _write_depth(writer, rec, bins.t_edges, gt_timing)
        pose_outside = 0
        if rec.poses is not None:
            poses = edge_poses(*rec.poses, bins.t_edges, source=f"{rec.name}: poses")
            writer.write_gt("cam_pose", poses.cam_pose)
            writer.write_gt("rel_pose", poses.rel_pose)
            pose_outside = poses.edges_outside
        seconds = time.perf_counter() - started
        report = ConversionReport(
            path=str(out_path),
            events_read=checker.seen,
            events_before_span=before,
            events_after_span=after,
            events_outside=outside,
            events_written=written,
            bins=bins.n_bins,
            pose_edges_outside=pose_outside,
            seconds=seconds,
            events_per_second=checker.seen / seconds if seconds > 0 else 0.0,
            **depth_stats,
        )
        writer.set_provenance(
            {
                **rec.provenance,
                "recording": rec.name,
                "t_start": rec.t_start,
                "t_end": rec.t_end,
                "bin_duration": bin_duration,
                "bin_cap": bin_cap,
                "gt_timing": gt_timing,
                "count_remap": count_remap,
                "focal_baseline": rec.focal_baseline,
                "conversion": asdict(report),
                "evdepth_version": evdepth.__version__,
            }
        )
    log.info(
        "%s: %d events read, %d written, %d outside the image after rectification, %d before / %d after the "
        "span, %d bins, %d depth frames, %.1f s (%.0f events/s) -> %s",
        rec.name,
        report.events_read,
        report.events_written,
        report.events_outside,
        before,
        after,
        report.bins,
        report.depth_frames,
        seconds,
        report.events_per_second,
        out_path,
    )
    return report
