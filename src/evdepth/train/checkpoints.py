"""Checkpoints: atomic writes, the MLflow run id stored next to them, and finding what to resume from.

A run's checkpoint folder holds Lightning checkpoints (``step_000100.ckpt`` offline,
``window_000050.ckpt`` online, ``last.ckpt``) and ``run.json`` — the MLflow tracking URI, experiment
and run id of the run that wrote them — so that a killed run resumes into the same MLflow run. Every
file is written to a temporary file in the same folder and moved into place with ``os.replace``: a
reader never sees half a checkpoint.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from lightning.pytorch.plugins.io import TorchCheckpointIO

from evdepth.atomic import atomic_path
from evdepth.errors import input_error

RUN_FILE = "run.json"
LAST = "last.ckpt"


class AtomicCheckpointIO(TorchCheckpointIO):
    """Lightning checkpoint IO that writes through a temporary file and ``os.replace``."""

    def save_checkpoint(
        self, checkpoint: dict[str, Any], path: str | os.PathLike, storage_options: Any | None = None
    ) -> None:
        if storage_options is not None:
            raise TypeError("AtomicCheckpointIO.save_checkpoint: storage_options are not supported")
        with atomic_path(path) as tmp:
            torch.save(checkpoint, tmp)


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


_STEP_IN_NAME = re.compile(r"_(\d+)$")


def _progress(path: Path) -> tuple[int, float]:
    """Sort key of a checkpoint: the step in its name (``step_000100`` / ``window_000050``), then mtime."""
    match = _STEP_IN_NAME.search(path.stem)
    return (int(match.group(1)) if match else -1, path.stat().st_mtime)


def latest_checkpoint(ckpt_dir: str | os.PathLike) -> Path | None:
    """The checkpoint to resume from in ``ckpt_dir``: ``last.ckpt``, else the ``*.ckpt`` of the highest step
    in its name (newest first among equals); None if the folder holds none (or does not exist)."""
    path = Path(ckpt_dir)
    if (path / LAST).is_file():
        return path / LAST
    found = sorted(path.glob("*.ckpt"), key=_progress) if path.is_dir() else []
    return found[-1] if found else None


def resolve_resume(resume: str | os.PathLike) -> tuple[Path, Path]:
    """(checkpoint file, checkpoint folder) to resume from.

    ``resume`` is a checkpoint file, a checkpoint folder (:func:`latest_checkpoint`) or a run folder with
    a ``checkpoints/`` subfolder. Raises a clear error if nothing usable is there.
    """
    path = Path(resume).expanduser()
    if path.is_dir() and (path / "checkpoints").is_dir():
        path = path / "checkpoints"
    if path.is_dir():
        found = latest_checkpoint(path)
        if found is None:
            raise input_error(
                "resume",
                "resume",
                "a checkpoint file or a folder with *.ckpt files",
                f"no checkpoint in {path}",
            )
        return found, path
    if not path.is_file():
        raise input_error(
            "resume", "resume", "an existing checkpoint file or folder", f"'{path}' does not exist"
        )
    return path, path.parent


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Load a Lightning checkpoint (on CPU), with a clear error if it is not one."""
    path = Path(path)
    if not path.is_file():
        raise input_error("checkpoint", "path", "an existing checkpoint file", f"'{path}' does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # torch raises many types for a corrupt or foreign file
        raise input_error(
            str(path),
            "checkpoint",
            "a Lightning checkpoint written by evdepth-train",
            f"unreadable file ({type(e).__name__}: {e})",
        ) from e
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        raise input_error(
            str(path),
            "checkpoint",
            "a Lightning checkpoint with a 'state_dict'",
            type(ckpt).__name__ if not isinstance(ckpt, dict) else sorted(ckpt)[:8],
        )
    return ckpt


def load_net_weights(net: torch.nn.Module, path: str | os.PathLike, prefix: str = "net.") -> None:
    """Load the network weights of a schedule checkpoint (keys ``net.*``) into ``net``.

    Raises a clear error naming the file if the checkpoint's network does not match ``net``.
    """
    state = load_checkpoint(path)["state_dict"]
    weights = {k[len(prefix) :]: v for k, v in state.items() if k.startswith(prefix)}
    if not weights:
        raise input_error(str(path), "state_dict", f"network weights under '{prefix}*'", sorted(state)[:8])
    try:
        net.load_state_dict(weights)
    except RuntimeError as e:
        raise input_error(
            str(path), "state_dict", f"weights matching {type(net).__name__}", str(e).splitlines()[0] + " ..."
        ) from e


def check_schedule_of(path: str | os.PathLike, ckpt: dict[str, Any], expected: str, option: str) -> None:
    """A clear error unless checkpoint ``ckpt`` (loaded from ``path``) was written by the schedule module
    ``expected`` (e.g. ``"OnlineSchedule"``); ``option`` is the ``schedule=`` choice that resumes it."""
    found = (ckpt.get("evdepth") or {}).get("schedule")
    if found != expected:
        raise input_error(
            str(path),
            "evdepth.schedule",
            f"a checkpoint of {expected} (written by schedule={option}) to resume with schedule={option}",
            repr(found),
        )
