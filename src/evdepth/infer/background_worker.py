"""One background thread that consumes items in order, so that output work overlaps the producer's.

Inference draws and encodes a window's frames (numpy, OpenCV: both release the GIL in their array work)
while the network runs on the next window; on two cores that is one core each. The queue is bounded
(``max_pending`` items), so a slow consumer holds the producer back instead of piling up windows.

An exception in the consumer stops it and is raised again in the producer's thread at its next
:meth:`BackgroundWorker.put` or at :meth:`~BackgroundWorker.close`; leaving the ``with`` block on an
exception cancels what is still queued. Either way the thread has ended when the block is left.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from types import TracebackType
from typing import Generic, TypeVar

from evdepth.checks import check_int

Item = TypeVar("Item")
_STOP = object()
# Seconds between checks of the consumer's health while the queue is full.
_POLL_S = 0.1


class BackgroundWorker(Generic[Item]):
    """Call ``consume(item)`` for every :meth:`put` item, in order, in one background thread."""

    def __init__(self, consume: Callable[[Item], None], max_pending: int = 2, name: str = "evdepth-output"):
        self._consume = consume
        self._queue: queue.Queue = queue.Queue(
            check_int("BackgroundWorker", "max_pending", max_pending, low=1)
        )
        self._error: BaseException | None = None
        self._cancelled = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def __enter__(self) -> BackgroundWorker[Item]:
        self._thread.start()
        return self

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            if self._error is None and not self._cancelled.is_set():
                try:
                    self._consume(item)
                except BaseException as e:  # handed to the producer's thread
                    self._error = e

    def _raise_error(self) -> None:
        if self._error is not None:
            raise self._error

    def put(self, item: Item) -> None:
        """Queue ``item`` (waiting while ``max_pending`` are queued); raises the consumer's error, if any."""
        while True:
            self._raise_error()
            try:
                self._queue.put(item, timeout=_POLL_S)
                return
            except queue.Full:
                continue

    def close(self) -> None:
        """Wait until every queued item is consumed; raises the consumer's error if it had one."""
        self._queue.put(_STOP)
        self._thread.join()
        self._raise_error()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
            return
        self._cancelled.set()
        self._queue.put(_STOP)
        self._thread.join()
