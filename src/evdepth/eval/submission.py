"""DSEC disparity benchmark submission: uint16 PNGs of the predicted disparity at the test timestamps.

The format of the benchmark (dsec.ifi.uzh.ch, "Disparity Submission Format"): one folder per test
sequence, named as the sequence (``interlaken_00_a``, ...), holding one PNG per timestamp of the
sequence's CSV in ``test_disparity_timestamps`` (lines ``<timestamp_us>, <file_index>`` after a
``# timestamp_us, file_index`` header), named ``<file_index as 6 digits>.png``. A PNG stores
``round(disparity * 256)`` as uint16 (0 = invalid; values clipped to [0, 65535]), in the rectified view of
the left event camera — the sequence file's grid.

A monocular network's depth has no metric scale, so the disparity written is ``ratio / depth`` with the
*approx.* ratio estimated on the training split (``disp_ratio_estimate`` of ``evdepth-eval split=train``,
docs/design.md §8). Each timestamp (µs, the clock of the sequence file's times [s] x 1e6, as the DSEC
reader writes them) takes, with ``timing="bin_end"`` (the authors' ``dsec.py``), the prediction at the end
edge of the bin whose span ``[start, end)`` holds it (a timestamp outside the bins is an error), or with
``timing="nearest_edge"`` the prediction at the nearest bin edge (a timestamp farther than ``tolerance``
from every predicted edge is an error).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from evdepth.atomic import atomic_path
from evdepth.checks import check_int, check_number, check_positive
from evdepth.errors import input_error

#: uint16 PNG value per pixel of disparity (DSEC / KITTI convention).
DISPARITY_PNG_SCALE = 256.0
UINT16_MAX = np.iinfo(np.uint16).max
#: Digits of the zero-padded file index in a PNG name.
INDEX_DIGITS = 6
#: Name of a sequence's timestamp file in DSEC's ``test_disparity_timestamps`` folder.
TIMESTAMPS_SUFFIX = ".csv"
MICROSECONDS = 1e-6


def encode_disparity(disparity: np.ndarray) -> np.ndarray:
    """(H, W) disparity [px] -> (H, W) uint16 ``round(d * 256)`` clipped to [0, 65535]; 0 where invalid.

    Non-finite or non-positive disparities are invalid (0); so is a positive one below 1/512 px, which
    rounds to 0.
    """
    d = np.asarray(disparity, dtype=np.float64)
    if d.ndim != 2:
        raise input_error("encode_disparity", "disparity", "an (H, W) array", f"shape {d.shape}")
    valid = np.isfinite(d) & (d > 0)
    scaled = np.where(valid, np.rint(np.where(valid, d, 0.0) * DISPARITY_PNG_SCALE), 0.0)
    return np.clip(scaled, 0, UINT16_MAX).astype(np.uint16)


def submission_path(root: str | os.PathLike, sequence: str, index: int) -> Path:
    """``<root>/<sequence>/<index as 6 digits>.png``."""
    index = check_int("submission", "file_index", index, low=0)
    return Path(root) / sequence / f"{index:0{INDEX_DIGITS}d}.png"


def write_disparity_png(path: str | os.PathLike, disparity: np.ndarray, compression: int) -> Path:
    """Write ``encode_disparity(disparity)`` as a 16-bit PNG at ``path``, atomically.

    ``compression``: the PNG zlib level 0-9 (``cv2.IMWRITE_PNG_COMPRESSION``; lossless at every level).
    """
    compression = check_int("submission", "compression", compression, low=0, high=9)
    ok, encoded = cv2.imencode(
        ".png", encode_disparity(disparity), [cv2.IMWRITE_PNG_COMPRESSION, compression]
    )
    if not ok:
        raise input_error(str(path), "disparity", "an image OpenCV can encode as PNG", "encoding failed")
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(encoded.tobytes())
    return path


def read_disparity_png(path: str | os.PathLike) -> np.ndarray:
    """(H, W) float64 disparity [px] of a DSEC uint16 PNG (0 = invalid)."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.dtype != np.uint16 or image.ndim != 2:
        found = "unreadable" if image is None else f"{image.dtype} {image.shape}"
        raise input_error(str(path), "png", "a single-channel uint16 PNG", found)
    return image.astype(np.float64) / DISPARITY_PNG_SCALE


def read_timestamps_csv(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(timestamps [µs] int64 (M,), file indices int64 (M,)) of a DSEC ``<sequence>.csv``.

    Lines ``<timestamp_us>, <file_index>``; lines starting with ``#`` are comments (the header).
    """
    path = Path(path)
    if not path.is_file():
        raise input_error(str(path), "timestamps", "an existing DSEC test timestamp CSV", "no such file")
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        parts = [p.strip() for p in text.split(",")]
        try:
            if len(parts) != 2:
                raise ValueError
            rows.append((int(parts[0]), int(parts[1])))
        except ValueError:
            raise input_error(
                str(path), f"line {number}", "'<timestamp_us>, <file_index>'", repr(text)
            ) from None
    if not rows:
        raise input_error(str(path), "timestamps", "at least one '<timestamp_us>, <file_index>' line", "none")
    stamps, indices = (np.array(c, dtype=np.int64) for c in zip(*rows, strict=True))
    if np.any(np.diff(stamps) <= 0):
        raise input_error(
            str(path), "timestamp_us", "increasing timestamps", "a timestamp not after the last"
        )
    if np.any(indices < 0) or len(set(indices.tolist())) != indices.size:
        raise input_error(str(path), "file_index", "distinct indices >= 0", "a repeated or negative index")
    return stamps, indices


def nearest_edges(t_edges: np.ndarray, times: np.ndarray, tolerance: float, source: str) -> np.ndarray:
    """For each time [s], the index of the nearest bin edge 1 ... n (edge 0 has no prediction).

    Args:
        t_edges: (n+1,) increasing bin edges [s].
        times: (M,) times [s].
        tolerance: the largest allowed |time - edge| [s].

    Raises:
        EvdepthInputError: a time farther than ``tolerance`` from every predicted edge (naming ``source``).
    """
    edges = np.asarray(t_edges, np.float64)[1:]
    times = np.asarray(times, np.float64)
    if edges.size == 0:
        raise input_error(source, "bins", "at least one bin", "none")
    right = np.clip(np.searchsorted(edges, times), 0, edges.size - 1)
    left = np.clip(right - 1, 0, edges.size - 1)
    pick = np.where(np.abs(edges[left] - times) <= np.abs(edges[right] - times), left, right)
    offset = np.abs(edges[pick] - times)
    if np.any(offset > tolerance):
        i = int(np.argmax(offset > tolerance))
        raise input_error(
            source,
            "timestamp",
            f"a time within {tolerance} s of a bin edge in [{edges[0]}, {edges[-1]}] s",
            f"{times[i]} s ({offset[i]:.6f} s away)",
        )
    return pick + 1


#: ``submission.timing``: which prediction a timestamp takes (module docstring).
TIMINGS = ("bin_end", "nearest_edge")


def bin_end_edges(t_edges: np.ndarray, times: np.ndarray, source: str) -> np.ndarray:
    """For each time [s], the end edge k + 1 of the bin k whose span ``[t_edges[k], t_edges[k+1])`` holds it.

    Raises:
        EvdepthInputError: a time outside ``[t_edges[0], t_edges[-1])`` (naming ``source``).
    """
    t_edges = np.asarray(t_edges, np.float64)
    times = np.asarray(times, np.float64)
    if t_edges.size < 2:
        raise input_error(source, "bins", "at least one bin", "none")
    outside = (times < t_edges[0]) | (times >= t_edges[-1])
    if np.any(outside):
        i = int(np.argmax(outside))
        expected = f"a time inside the bins [{t_edges[0]}, {t_edges[-1]}) s"
        raise input_error(source, "timestamp", expected, f"{times[i]} s")
    return np.searchsorted(t_edges, times, side="right")


@dataclass
class SequencePlan:
    """What to write for one sequence file: ``sequence`` (folder name) and ``edges`` (edge -> file index)."""

    sequence: str
    edges: dict[int, int]
    written: set[int] = field(default_factory=set)


class SubmissionWriter:
    """Writes the submission PNGs while the network runs (an ``on_depth`` callback of ``evaluate_sequences``).

    Args:
        root: the submission folder (one subfolder per sequence).
        plans: one :class:`SequencePlan` per evaluated file, in the evaluation's file order.
        ratio: the approx. disparity ratio: disparity = ``ratio / depth`` [px].
        compression: PNG zlib level 0-9.
    """

    def __init__(
        self, root: str | os.PathLike, plans: Sequence[SequencePlan], ratio: float, compression: int
    ) -> None:
        self.root = Path(root)
        if self.root.exists() and not self.root.is_dir():
            raise input_error(
                "submission.dir", "dir", "a folder (created if missing)", f"'{self.root}' is a file"
            )
        self.plans = list(plans)
        self.ratio = check_positive("submission", "disparity.approx_ratio", ratio)
        self.compression = check_int("submission", "compression", compression, low=0, high=9)

    def __call__(self, file_index: int, edge: int, depth: np.ndarray) -> None:
        plan = self.plans[file_index]
        index = plan.edges.get(edge)
        if index is None:
            return
        depth = np.asarray(depth, np.float64)
        disparity = np.zeros_like(depth)
        positive = np.isfinite(depth) & (depth > 0)
        disparity[positive] = self.ratio / depth[positive]
        write_disparity_png(submission_path(self.root, plan.sequence, index), disparity, self.compression)
        plan.written.add(edge)

    def missing(self) -> list[str]:
        """``<sequence>/<file index>`` of every planned PNG not written (e.g. ``max_bins`` cut it off)."""
        return [
            f"{plan.sequence}/{index:0{INDEX_DIGITS}d}"
            for plan in self.plans
            for edge, index in sorted(plan.edges.items())
            if edge not in plan.written
        ]


def plan_sequence(
    sequence: str,
    t_edges: np.ndarray,
    timestamps_dir: str | os.PathLike,
    tolerance: float,
    timing: str = "nearest_edge",
) -> SequencePlan:
    """The plan of one sequence file: its ``<timestamps_dir>/<sequence>.csv`` matched to its bin edges
    (``timing``: :data:`TIMINGS`; ``tolerance`` [s] bounds ``nearest_edge`` only)."""
    if timing not in TIMINGS:
        raise input_error("submission.timing", "timing", f"one of {list(TIMINGS)}", repr(timing))
    tolerance = check_number("submission.tolerance", "tolerance", tolerance, low=0)
    csv_path = Path(timestamps_dir) / f"{sequence}{TIMESTAMPS_SUFFIX}"
    stamps, indices = read_timestamps_csv(csv_path)
    if timing == "bin_end":
        edges = bin_end_edges(t_edges, stamps * MICROSECONDS, str(csv_path))
    else:
        edges = nearest_edges(t_edges, stamps * MICROSECONDS, tolerance, str(csv_path))
    if len(set(edges.tolist())) != edges.size:
        raise input_error(
            str(csv_path), "timestamp_us", "timestamps on distinct bin edges", "two on one edge"
        )
    return SequencePlan(sequence, dict(zip(edges.tolist(), indices.tolist(), strict=True)))
