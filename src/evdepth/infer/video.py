"""An MP4 file written frame by frame with OpenCV's ``VideoWriter``, atomically.

The frames go to a temporary file in the destination folder (its name ends in ``.mp4``: OpenCV picks the
container from the suffix); :meth:`Mp4Writer.close` finishes it and moves it into place, so a reader never
sees a half-written video, and an error or Ctrl-C inside the ``with`` block removes the temporary file.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from types import TracebackType

import cv2
import numpy as np

from evdepth.atomic import atomic_path
from evdepth.checks import check_positive
from evdepth.errors import input_error

#: The MPEG-4 Part 2 codec: in every OpenCV build with FFmpeg, played by common players.
DEFAULT_CODEC = "mp4v"


class Mp4Writer:
    """Write RGB uint8 frames (h, w, 3), all of one size (that of the first), into ``path`` at ``fps``.

    Use as a context manager; the file exists (complete) only after a clean exit.
    """

    def __init__(self, path: str | os.PathLike, fps: float, codec: str = DEFAULT_CODEC) -> None:
        self.path = Path(path)
        self.fps = check_positive(str(self.path), "fps", fps)
        if not isinstance(codec, str) or len(codec) != 4:
            raise input_error(str(self.path), "codec", "a four-character code such as 'mp4v'", repr(codec))
        self.codec = codec
        self.frames = 0
        self._writer: cv2.VideoWriter | None = None
        self._size: tuple[int, int] | None = None
        self._stack = contextlib.ExitStack()
        self._atomic_tmp: Path | None = None
        self._tmp: Path | None = None

    def __enter__(self) -> Mp4Writer:
        self._stack = contextlib.ExitStack()
        self._atomic_tmp = self._stack.enter_context(atomic_path(self.path))
        self._tmp = self._atomic_tmp.with_name(self._atomic_tmp.name + self.path.suffix)
        return self

    def write(self, rgb: np.ndarray) -> None:
        """Append one frame (h, w, 3) uint8 RGB; h and w even, equal to the first frame's."""
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise input_error(
                str(self.path), "frame", "an (h, w, 3) uint8 RGB array", f"{rgb.shape} {rgb.dtype}"
            )
        size = (rgb.shape[1], rgb.shape[0])
        if self._writer is None:
            if size[0] % 2 or size[1] % 2:
                raise input_error(
                    str(self.path), "frame", "an even width and height", f"{size[0]} x {size[1]}"
                )
            writer = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*self.codec), self.fps, size)
            if not writer.isOpened():
                raise input_error(
                    str(self.path),
                    "codec",
                    f"a codec this OpenCV build can write ({cv2.__version__})",
                    f"{self.codec!r} failed to open",
                )
            self._writer, self._size = writer, size
        elif size != self._size:
            raise input_error(str(self.path), "frame", f"the size of the first frame {self._size}", size)
        self._writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))  # faster than a reversed-stride copy
        self.frames += 1

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> bool:
        if self._writer is not None:
            self._writer.release()
        try:
            if exc_type is None:
                if self.frames == 0:
                    raise input_error(str(self.path), "video", "at least one frame", "none written")
                os.replace(self._tmp, self._atomic_tmp)
        except BaseException as error:
            self._remove_tmp()
            self._stack.__exit__(type(error), error, error.__traceback__)
            raise
        self._remove_tmp()
        return bool(self._stack.__exit__(exc_type, exc, tb))

    def _remove_tmp(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            os.remove(self._tmp)
