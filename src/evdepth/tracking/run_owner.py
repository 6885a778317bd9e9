"""Which process owns an MLflow run, so that a later job can close the runs of a process that died without
closing them (``kill -9``, an out-of-memory kill, a power cut).

A run started with :func:`owner_tags` carries its host name, process id and the process's start time (clock
ticks since boot, ``/proc/<pid>/stat`` field 22, so that a recycled pid is not taken for the owner). A run of
this host still RUNNING whose owner is gone is abandoned: :func:`close_abandoned_runs` marks it KILLED.
Runs of other hosts and runs without the tags (started by other code) are never touched.
"""

from __future__ import annotations

import os
import platform
from collections.abc import Mapping
from pathlib import Path

from mlflow.tracking import MlflowClient

from evdepth.atomic import process_exists

HOST_TAG = "evdepth.host"
PID_TAG = "evdepth.pid"
STARTED_TAG = "evdepth.pid_started"
# Fields of /proc/<pid>/stat after the command name's closing parenthesis start at field 3 (state);
# field 22 is the process's start time.
_START_FIELD = 22 - 3


def _start_ticks(pid: int) -> str | None:
    """Start time of process ``pid`` [clock ticks since boot], None where there is no such process (or no
    ``/proc``)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[_START_FIELD]


def owner_tags() -> dict[str, str]:
    """The tags naming this process as a run's owner."""
    pid = os.getpid()
    return {HOST_TAG: platform.node(), PID_TAG: str(pid), STARTED_TAG: _start_ticks(pid) or ""}


def owner_alive(tags: Mapping[str, str]) -> bool | None:
    """Whether the owner named by a run's ``tags`` still runs; None where this host cannot tell (another
    host, no owner tags)."""
    if tags.get(HOST_TAG) != platform.node() or not str(tags.get(PID_TAG, "")).isdigit():
        return None
    pid = int(tags[PID_TAG])
    started = _start_ticks(pid)
    if started is not None:
        return not tags.get(STARTED_TAG) or started == tags[STARTED_TAG]
    if Path("/proc/self/stat").exists():
        return False  # /proc works here and has no such process
    return process_exists(pid)


def close_abandoned_runs(client: MlflowClient, experiment_id: str) -> list[str]:
    """Mark KILLED every RUNNING run of ``experiment_id`` whose owner process on this host is gone.

    Returns:
        The ids of the runs closed.
    """
    running = client.search_runs([experiment_id], filter_string="attributes.status = 'RUNNING'")
    closed = []
    for run in running:
        if owner_alive(run.data.tags) is False:
            client.set_terminated(run.info.run_id, "KILLED")
            closed.append(run.info.run_id)
    return closed
