"""The on-disk sequence format of evdepth (HDF5): writer, validating reader with O(1) window access.

Modules: :mod:`.schema` (constants and the checks the writer and the reader share), :mod:`.writer`
(:func:`write_sequence`, :class:`SequenceWriter`), :mod:`.reader` (:class:`SequenceFile`).

Every data source (the synthetic world, MVSEC, DSEC, UZH-FPV, AEDAT4) is converted once into this
layout and read by one datamodule (docs/design.md §9).

Layout (format version ``FORMAT_VERSION`` = 1; n = number of bins, N = number of events, H x W = sensor):

===========================  =====================  =================================================
path                         dtype, shape           meaning
===========================  =====================  =================================================
``/events/t``                float64 (N,)           timestamps [s], sorted non-decreasing
``/events/x``                float32 (N,)           column [px], in [0, W)
``/events/y``                float32 (N,)           row [px], in [0, H)
``/events/p``                int8 (N,)              polarity, -1 or +1
``/bins/offsets``            int64 (n + 1,)         bin i: events ``offsets[i]:offsets[i+1]``, 0 ... N
``/bins/t_edges``            float64 (n + 1,)       bin i spans ``[t_edges[i], t_edges[i + 1]]`` [s]
``/calib/K``                 float64 (3, 3)         rectified pinhole intrinsics [px]
``/gt/depth`` (optional)     float32 (n + 1, H, W)  z-depth [m] at every bin edge, 0 = invalid
``/gt/rel_pose`` (optional)  float32 (n, 6)         (axis-angle [rad], translation [m]), edge j+1 to j
``/gt/cam_pose`` (optional)  float64 (n + 1, 4, 4)  camera-to-world at every bin edge
``/gt/flow`` (optional)      float32 (n, 2, H, W)   forward flow [px/bin], on the grid of edge j
``/gt/flow_bwd`` (optional)  float32 (n, 2, H, W)   backward flow [px/bin], on the grid of edge j + 1
===========================  =====================  =================================================

Recorded (real) data adds, all optional (files without them read exactly as before):

==============================  =====================  ==============================================
path                            dtype, shape           meaning
==============================  =====================  ==============================================
``/events/x_raw``, ``y_raw``    uint16 (N,)            the event's raw sensor pixel (column, row)
``/calib/rect_to_raw``          float32 (H, W, 2)      raw (x, y) each pixel samples (NaN = none);
                                                       attributes ``raw_height``, ``raw_width``,
                                                       ``subsample`` (int), ``interpolation``
                                                       (``nearest`` / ``bilinear``; absent: bilinear)
``/gt/depth_edges``             int64 (m,)             the edges that have a GT depth frame,
                                                       strictly increasing in [0, n]
``/gt/depth_times``             float64 (m,)           timestamp [s] of each of those GT frames
==============================  =====================  ==============================================

``/events/x``, ``/events/y`` then hold the rectified coordinates, and the count frames of the network are
built from the raw ones (counted on raw pixels, remapped through ``rect_to_raw``:
:class:`evdepth.events.frames.RawRemap`); the raw coordinates, ``rect_to_raw`` and its attributes come
together or not at all. With ``depth_edges``, ``/gt/depth`` is *sparse*: only those edges were written
(one chunk each) and every other edge reads as zeros (= invalid, fill value 0), so a reader needs no
special case; ``depth_times - t_edges[depth_edges]`` is each frame's offset from its edge. Without
``depth_edges`` a ``/gt/depth`` holds a frame at every edge.

Root attributes: ``format_version`` (int), ``height``, ``width`` (int, pixels) and ``provenance``
(JSON text of :attr:`Sequence.attrs`: source, generator config, seed, software version, ...).
The conventions of every field are those of :class:`evdepth.events.sequence.Sequence`.

Storage: event arrays are chunked along N (``EVENT_CHUNK`` events per chunk) and GT maps one chunk
per bin edge / bin, so reading a window touches only the chunks it needs. Compression is off by
default: LZF and gzip make files of simulated sequences only slightly smaller (GT maps dominate; float
coordinates and timestamps hardly compress) and slow the reads of incompressible events, so
``write_sequence(..., compression="lzf" | "gzip")`` is an opt-in (figures: docs/benchmarks.md).

Validation: opening a :class:`SequenceFile` checks, with errors naming the file, the field and what was
expected, that the file is readable HDF5, that every group / dataset / attribute exists with the right
dtype and shape, the format version, the bin index (monotone offsets matching the event count, sorted
edges) and that the sequence is not empty. By default (``check="full"``) it also scans the event
arrays in chunks: sorted finite timestamps, every event inside its bin's time span, coordinates inside
the sensor and polarity in {-1, +1}. The scan reads 21 bytes per event, cheap against generating or
training on them (``jobs/bench_data.py``: ``open_full``), so it is on by default; ``check="index"`` skips
it for files already validated, e.g. those :func:`write_sequence` wrote (it runs the same checks).
GT maps are checked for finite (and, for depth, non-negative) values when read.
"""

from evdepth.data.format.reader import SequenceFile
from evdepth.data.format.schema import FORMAT_VERSION
from evdepth.data.format.writer import SequenceWriter, write_sequence

__all__ = ["FORMAT_VERSION", "SequenceFile", "SequenceWriter", "write_sequence"]
