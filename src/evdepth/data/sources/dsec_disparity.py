"""DSEC disparity ground truth (:mod:`evdepth.data.sources.dsec`): the ``disparity/event`` PNGs paired with
``disparity/timestamps.txt``, and depth = f·b / disparity."""

from __future__ import annotations

import stat
from pathlib import Path

import cv2
import numpy as np

from evdepth.errors import input_error

DISPARITY_FOLDER = Path("disparity") / "event"
DISPARITY_TIMESTAMPS_FILE = Path("disparity") / "timestamps.txt"
#: DSEC stores disparity as uint16 PNGs of disparity × 256 (0 = no ground truth).
DISPARITY_SCALE = 256.0


def read_disparity_timestamps(path: Path) -> np.ndarray:
    """The µs timestamps (int64 (M,), one per line, increasing) of a ``disparity/timestamps.txt``."""
    path = Path(path)
    if not path.is_file():
        raise input_error(str(path), "timestamps.txt", "an existing DSEC disparity timestamp file", "missing")
    try:
        stamps = np.loadtxt(path, dtype=np.int64, comments="#", ndmin=1)
    except ValueError as error:
        raise input_error(str(path), "timestamps", "one integer µs timestamp per line", str(error)) from None
    if stamps.ndim != 1 or np.any(np.diff(stamps) <= 0):
        raise input_error(str(path), "timestamps", "one increasing µs timestamp per line", stamps.shape)
    return stamps


def _file_kind(path: Path) -> str:
    """What ``path`` is, in words (for an error about a path that is not a regular file)."""
    try:
        mode = path.stat().st_mode
    except OSError as error:
        return f"unreadable ({error.strerror})"
    kinds = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISDIR, "a folder"), (stat.S_ISSOCK, "a socket"))
    kinds += ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))
    return next((name for test, name in kinds if test(mode)), "not a regular file")


def require_regular_file(path: Path, field: str, expected: str) -> Path:
    """``path`` if it is a regular file (or a link to one); else a clear error naming it and what it is.
    Opening a FIFO would block for ever (``cv2.imread`` waits for a writer), a device would read for ever."""
    if not path.is_file():
        raise input_error(str(path), field, expected, _file_kind(path))
    return path


def disparity_frames(sequence: Path) -> list[tuple[int, Path]]:
    """(timestamp [µs], PNG path) of every disparity map of a sequence folder, in time order; [] when
    the sequence has no ``disparity/event`` folder (test sequences). The sorted PNG names pair with the
    lines of ``disparity/timestamps.txt``; different counts are an error, and so is a PNG name that is not a
    regular file (a FIFO would block the reader for ever)."""
    folder = Path(sequence) / DISPARITY_FOLDER
    if not folder.is_dir():
        return []
    pngs = [require_regular_file(png, "disparity", "a PNG file") for png in sorted(folder.glob("*.png"))]
    stamps_path = Path(sequence) / DISPARITY_TIMESTAMPS_FILE
    stamps = read_disparity_timestamps(stamps_path)
    if len(stamps) != len(pngs):
        expected = f"one timestamp per PNG of {folder} ({len(pngs)})"
        raise input_error(str(stamps_path), "timestamps", expected, f"{len(stamps)} lines")
    return [(int(t), png) for t, png in zip(stamps, pngs, strict=True)]


def read_disparity(path: Path, height: int, width: int) -> np.ndarray:
    """Disparity [px] float32 (height, width) of a DSEC uint16 PNG (value / 256), 0 = invalid."""
    image = cv2.imread(str(require_regular_file(Path(path), "disparity", "a PNG file")), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise input_error(str(path), "disparity", "a readable PNG", "unreadable or missing")
    if image.dtype != np.uint16 or image.shape != (height, width):
        expected = f"a uint16 image of shape ({height}, {width})"
        raise input_error(str(path), "disparity", expected, f"{image.dtype} {image.shape}")
    return image.astype(np.float32) / np.float32(DISPARITY_SCALE)


def depth_from_disparity(disparity: np.ndarray, focal_baseline: float) -> np.ndarray:
    """z-depth [m] float32 (same shape) = f·b [px·m] / disparity [px]; 0 where disparity is 0."""
    disparity = np.asarray(disparity, dtype=np.float32)
    depth = np.zeros_like(disparity)
    valid = disparity > 0
    depth[valid] = np.float32(focal_baseline) / disparity[valid]
    return depth
