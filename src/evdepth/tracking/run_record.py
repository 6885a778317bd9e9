"""What a run's checkpoint folder records about its MLflow run: ``run.json`` (:class:`RunRecord`).

``run.json`` holds the MLflow tracking URI, experiment and run id of the run that wrote the folder's
checkpoints, so that a killed run resumes into the same MLflow run (:mod:`evdepth.train.checkpoints` checks
it against its checkpoints; :mod:`evdepth.tracking.run_lifecycle` reopens the run). Written atomically.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from evdepth.atomic import atomic_path
from evdepth.errors import input_error

RUN_FILE = "run.json"


@dataclass
class RunRecord:
    """Where a run logs: enough to reopen the same MLflow run when resuming.

    ``schedule`` names the schedule of a multi-stage parent run (``pretrain_online``); None otherwise.
    """

    tracking_uri: str
    experiment_id: str
    run_id: str
    parent_run_id: str | None = None
    schedule: str | None = None


def write_run_record(ckpt_dir: str | os.PathLike, record: RunRecord) -> Path:
    """Write ``run.json`` into ``ckpt_dir`` atomically; returns its path."""
    path = Path(ckpt_dir) / RUN_FILE
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(asdict(record), indent=2))
    return path


def read_run_record(ckpt_dir: str | os.PathLike) -> RunRecord | None:
    """The ``run.json`` of ``ckpt_dir``, or None if there is none."""
    path = Path(ckpt_dir) / RUN_FILE
    if not path.is_file():
        return None
    try:
        return RunRecord(**json.loads(path.read_text()))
    except (json.JSONDecodeError, TypeError) as e:
        raise input_error(str(path), "run record", "JSON with tracking_uri, experiment_id, run_id", e) from e


def describe_changes(changes: Mapping[str, tuple[Any, Any]]) -> str:
    """``"schedule.lr: 0.0001 -> 0.001; ..."`` of a resumed run's changed settings ``{key: (old, new)}``
    (:func:`evdepth.train.checkpoints.config_changes`)."""
    return "; ".join(f"{key}: {old!r} -> {new!r}" for key, (old, new) in changes.items())
