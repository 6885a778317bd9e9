"""Free disk space checked before large writes, so that a full disk is one clear line, not a crash.

HDF5 does not fail cleanly when its disk fills mid-write (a conversion into a full folder ended in a
segmentation fault after hundreds of HDF5 error lines), and ``torch.save`` reports it as an internal
``enforce fail ... unexpected pos``. Writers of large files therefore ask :func:`require_free_space` before
each large write; :func:`disk_full_error` recognises the other writers' ENOSPC errors for the apps' one-line
report (:func:`evdepth.apps.cli.cli_errors`).
"""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

from evdepth.errors import input_error

#: The errno values of a full disk or quota.
DISK_FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)
#: Bytes kept free beyond a write's own size: HDF5's metadata and chunk caches are flushed later than the
#: data they describe, and other files (logs, checkpoints) share the disk.
SPACE_MARGIN = 16 * 2**20


def free_bytes(folder: str | os.PathLike) -> int:
    """Free bytes on the file system of ``folder`` (or of its nearest existing parent)."""
    path = Path(folder)
    while not path.exists() and path != path.parent:
        path = path.parent
    return shutil.disk_usage(path).free


def require_free_space(folder: str | os.PathLike, needed: int, what: str) -> None:
    """Refuse a write of ``needed`` bytes into ``folder`` that would leave less than :data:`SPACE_MARGIN`.

    Raises:
        EvdepthInputError: naming the folder, what was to be written, and the free space.
    """
    free = free_bytes(folder)
    if needed + SPACE_MARGIN > free:
        raise input_error(
            str(folder),
            "free space",
            f"{(needed + SPACE_MARGIN) / 2**20:.1f} MiB free for {what} "
            f"({SPACE_MARGIN / 2**20:.0f} MiB kept free)",
            f"{free / 2**20:.1f} MiB free on its disk",
        )


def disk_full_error(error: BaseException) -> OSError | None:
    """The full-disk (or quota) ``OSError`` that ``error`` is or was raised from, None if there is none."""
    seen = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        if isinstance(error, OSError) and error.errno in DISK_FULL_ERRNOS:
            return error
        error = error.__cause__ or error.__context__
    return None


def describe_disk_full(error: OSError) -> str:
    """One line: the file that could not be written and the free space left on its disk."""
    if error.filename is None:
        return f"no space left on device ({error.strerror})"
    folder = Path(os.fsdecode(error.filename)).parent
    return (
        f"no space left on device writing '{os.fsdecode(error.filename)}' "
        f"({free_bytes(folder) / 2**20:.1f} MiB free in '{folder}'); nothing half-written was kept"
    )
