"""Atomic file writes: a reader never sees a half-written file, and a crash leaves the old one intact.

Every writer of user data in evdepth (sequences, checkpoints, CSVs, figures, JSON) goes through
:func:`atomic_path`: it writes a temporary file in the destination folder and ``os.replace``-s it.
"""

from __future__ import annotations

import contextlib
import csv
import os
import uuid
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

from evdepth.disk_space import DISK_FULL_ERRNOS


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path in the folder of ``path``; on success it replaces ``path`` atomically.

    The caller creates the temporary file (so it gets the usual permissions, 0666 minus the umask).
    On any exception (KeyboardInterrupt included) the temporary file is removed and ``path`` is left
    as it was, so no reader ever sees a half-written file; a full disk is re-raised naming ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:12]}.tmp"
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException as e:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        if isinstance(e, OSError) and e.errno in DISK_FULL_ERRNOS and e.filename is None:
            raise OSError(e.errno, e.strerror, str(path)) from e  # a write's own error names no file
        raise


def temp_file_writer(path: Path) -> int | None:
    """The process id in the name of a temporary file of :func:`atomic_path`
    (``.<name>.<pid>.<hex>.tmp``); None for any other name."""
    parts = path.name.rsplit(".", 3)  # ".<name>", "<pid>", "<hex>", "tmp"
    if len(parts) == 4 and parts[0].startswith(".") and parts[1].isdigit() and parts[3] == "tmp":
        return int(parts[1])
    return None


def process_exists(pid: int) -> bool:
    """Whether a process with id ``pid`` runs on this machine (one of another user counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_temp_files(folder: str | os.PathLike, pids: set[int]) -> list[Path]:
    """Remove the temporary files that :func:`atomic_path` users with process ids ``pids`` left under
    ``folder`` (recursively), e.g. after those processes were killed; returns the paths removed."""
    removed = []
    for path in Path(folder).rglob(".*.tmp"):
        if temp_file_writer(path) in pids:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed.append(path)
    return removed


def remove_dead_writers_temp_files(folder: str | os.PathLike) -> list[tuple[Path, int]]:
    """Remove the temporary files of :func:`atomic_path` under ``folder`` (recursively) whose writing process
    no longer exists (killed with SIGKILL, or the machine went down): they would never be removed otherwise.
    Files of running processes (another job writing the same cache) are kept. Returns (path, size in bytes)
    of each file removed.

    The writer is recognised by the process id in the file name, on this machine: a cache folder shared by
    several machines must not be written from two of them at once (a writer elsewhere looks dead here).
    """
    removed = []
    for path in Path(folder).rglob(".*.tmp"):
        pid = temp_file_writer(path)
        if pid is None or pid == os.getpid() or process_exists(pid):
            continue
        with contextlib.suppress(FileNotFoundError):
            size = path.stat().st_size
            path.unlink()
            removed.append((path, size))
    return removed


def write_csv_rows(path: str | os.PathLike, fieldnames: Iterable[str], rows: Iterable[Mapping]) -> Path:
    """Write ``rows`` (mappings keyed by ``fieldnames``) as a CSV with a header row, atomically."""
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(fieldnames))
        writer.writeheader()
        writer.writerows(rows)
    return path
