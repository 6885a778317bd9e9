"""Stream the inference panels to a Rerun viewer (``rerun-sdk``, the optional extra ``evdepth[live]``).

Per bin, on the timelines ``bin`` (the bin's index) and ``time`` (its end edge [s], the file's clock), the
entities ``<sequence>/events``, ``<sequence>/iwe`` and ``<sequence>/inverse_depth`` get the panel images of
:mod:`evdepth.infer.frame_canvas` (RGB, unscaled, the same colour maps as the video) and ``<sequence>/frame``
the whole video frame. ``rerun`` is imported only here, when a stream is opened.

Where the data go: ``save`` (an ``.rrd`` file, opened later with ``rerun <file>``), else ``connect`` (the gRPC
URL of a viewer already running, e.g. ``rerun+http://127.0.0.1:9876/proxy``), else a viewer is spawned.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import ModuleType

import numpy as np

from evdepth.errors import input_error

#: The pip requirement named when ``rerun`` is missing.
RERUN_REQUIREMENT = "rerun-sdk (pip install 'evdepth[live]')"


def import_rerun() -> ModuleType:
    """The ``rerun`` module, or a clear error saying how to install it."""
    try:
        import rerun
    except ImportError as e:
        raise input_error(
            "live", "live", f"the Rerun SDK installed: {RERUN_REQUIREMENT}", "not installed"
        ) from e
    return rerun


class RerunStream:
    """A Rerun recording the inference loop logs its panels into (module docstring)."""

    def __init__(
        self,
        application_id: str,
        *,
        save: str | os.PathLike | None = None,
        connect: str | None = None,
    ) -> None:
        rr = import_rerun()
        self._rr = rr
        self.recording = rr.RecordingStream(application_id)
        if save is not None:
            path = Path(save)
            path.parent.mkdir(parents=True, exist_ok=True)
            self.recording.save(str(path))
        elif connect is not None:
            self.recording.connect_grpc(str(connect))
        else:
            self.recording.spawn()

    def log(self, sequence: str, bin_index: int, time: float, panels: dict[str, np.ndarray]) -> None:
        """Log ``panels`` (entity name -> (h, w, 3) uint8 RGB) of bin ``bin_index`` at ``time`` [s]."""
        rec = self.recording
        rec.set_time("bin", sequence=int(bin_index))
        rec.set_time("time", duration=float(time))
        for name, rgb in panels.items():
            rec.log(f"{sequence}/{name}", self._rr.Image(rgb))

    def close(self) -> None:
        """Flush what was logged and close the sink (the file is complete, the viewer keeps the data)."""
        self.recording.flush()
        self.recording.disconnect()
