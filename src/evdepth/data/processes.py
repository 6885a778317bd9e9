"""Worker processes of the data pipeline, started safely from any parent (a plain run or a joblib job).

Inside a job of Hydra's joblib launcher the parent is a loky worker, whose process-wide start method is
"loky". Children started through the standard library then either adopt that method at bootstrap (spawn:
it fails before loky can be imported, and ``multiprocessing.Pool`` re-spawns them without end) or are
started by loky's own reducer (the DataLoader: a pickling error). Both are avoided by resetting the
process-wide method to a standard one and asking for an explicit context.
"""

from __future__ import annotations

import multiprocessing
from multiprocessing.context import BaseContext


def worker_context(method: str | None = None) -> BaseContext:
    """The multiprocessing context ``method`` ("fork", "spawn", "forkserver"; None: the platform default).

    If the process-wide start method is not a standard one (a loky worker), it is first reset to
    ``method``, so that spawned children bootstrap with a method they know.
    """
    methods = multiprocessing.get_all_start_methods()
    method = methods[0] if method is None else method
    if multiprocessing.get_start_method(allow_none=True) not in (None, *methods):
        multiprocessing.set_start_method(method, force=True)
    return multiprocessing.get_context(method)
