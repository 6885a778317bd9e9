"""Checkpoints: safe atomic writes and reads, the MLflow run id stored next to them, what to resume from.

A run's checkpoint folder holds Lightning checkpoints (``step_000100.ckpt`` offline,
``window_000050.ckpt`` online, ``last.ckpt``) and ``run.json`` (:mod:`evdepth.tracking.run_record`) — the
MLflow tracking URI, experiment and run id of the run that wrote them — so that a killed run resumes into
the same MLflow run. Every
file is written to a temporary file in the same folder and moved into place with ``os.replace``: a
reader never sees half a checkpoint. A checkpoint whose network weights are not all finite is never
written (:class:`AtomicCheckpointIO`), and every checkpoint is read with ``weights_only=True``
(:func:`~evdepth.eval.weights.load_torch_file`: reading one never runs code).

A checkpoint also records (``checkpoint["evdepth"]``, written by the schedule) the MLflow run id of the job
that wrote it and the job's resolved config: a resume checks that the folder's ``run.json`` names the same
run (:func:`check_run_of`) and that the config is the same up to :data:`RESUME_FREE_KEYS` and the keys the
user allows (:func:`config_changes`).
"""

from __future__ import annotations

import errno
import os
import re
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import torch
from lightning.pytorch.plugins.io import TorchCheckpointIO

from evdepth.atomic import atomic_path
from evdepth.disk_space import SPACE_MARGIN, free_bytes
from evdepth.errors import input_error
from evdepth.eval.weights import first_non_finite, load_torch_file
from evdepth.tracking.run_record import RUN_FILE, RunRecord, describe_changes
from evdepth.train.recurrent import NonFiniteError

LAST = "last.ckpt"


#: Keys of the train config (dotted prefixes) that may differ when a run is resumed: where things are read
#: and written, how often to log, validate and checkpoint, how long to train. None of them changes what a
#: learning step computes; every other key must be the run's (or be listed in ``resume_allow``).
RESUME_FREE_KEYS = (
    "resume",
    "resume_allow",
    "threads",
    "cache_root",
    "logger",
    "callbacks",
    "evaluate",
    "model.batch_over_time",
    "model.channels_last",
    "data.num_workers",
    "data.generate_workers",
    "schedule.init_checkpoint",
    "schedule.fused_adam",  # the same Adam update and state, another implementation
    "trainer.max_steps",
    "trainer.max_epochs",
    "trainer.max_time",
    "trainer.limit_val_batches",
    "trainer.val_check_interval",
    "trainer.check_val_every_n_epoch",
    "trainer.num_sanity_val_steps",
    "trainer.log_every_n_steps",
    "trainer.enable_progress_bar",
    "trainer.enable_model_summary",
)


def check_finite_weights(checkpoint: Mapping[str, Any], path: str | os.PathLike) -> None:
    """A :class:`NonFiniteError` naming ``path`` and the first tensor of ``checkpoint["state_dict"]`` that
    holds NaN or inf (such a checkpoint would only spread a broken network)."""
    state = checkpoint.get("state_dict", {})
    found = first_non_finite(state)
    if found is not None:
        key, bad = found
        raise NonFiniteError(
            f"{path}: not written: weight '{key}' {tuple(state[key].shape)} holds {bad} non-finite values"
        )


class AtomicCheckpointIO(TorchCheckpointIO):
    """Lightning checkpoint IO: atomic writes of finite weights only, reads with ``weights_only=True``."""

    def save_checkpoint(
        self, checkpoint: dict[str, Any], path: str | os.PathLike, storage_options: Any | None = None
    ) -> None:
        if storage_options is not None:
            raise TypeError("AtomicCheckpointIO.save_checkpoint: storage_options are not supported")
        check_finite_weights(checkpoint, path)
        with atomic_path(path) as tmp:
            try:
                torch.save(checkpoint, tmp)
            except RuntimeError as e:  # torch reports a full disk as "enforce fail ... unexpected pos"
                if free_bytes(Path(path).parent) < SPACE_MARGIN:
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path)) from e
                raise

    def load_checkpoint(
        self,
        path: str | os.PathLike,
        map_location: Callable | None = None,
        weights_only: bool | None = None,
    ) -> dict[str, Any]:
        # Lightning's resume (``ckpt_path``) reads through here: always the safe reader, whatever Lightning
        # asks for; tensors come to the CPU and Lightning moves them to the device.
        return load_checkpoint(path)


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
    """Load a Lightning checkpoint (on CPU, ``weights_only=True``), with a clear error if it is not one."""
    path = Path(path)
    if not path.is_file():
        raise input_error("checkpoint", "path", "an existing checkpoint file", f"'{path}' does not exist")
    ckpt = load_torch_file(path)
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        raise input_error(
            str(path),
            "checkpoint",
            "a Lightning checkpoint with a 'state_dict'",
            type(ckpt).__name__ if not isinstance(ckpt, dict) else sorted(ckpt)[:8],
        )
    return ckpt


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


def check_run_of(path: str | os.PathLike, ckpt: Mapping[str, Any], record: RunRecord | None) -> None:
    """A clear error unless checkpoint ``ckpt`` (loaded from ``path``) was written by the run of ``record``
    (the ``run.json`` of its folder; None: the folder has none, nothing to check). A checkpoint that records
    no run id (written before evdepth recorded it) cannot be checked and is accepted.

    A folder whose ``run.json`` names another run than its checkpoints was written by two jobs (e.g. two runs
    given the same ``hydra.run.dir``): resuming it would continue one run's weights in the other's MLflow run.
    """
    recorded = ckpt.get("evdepth") or {}
    if record is None or "run_id" not in recorded:
        return
    written_by = recorded["run_id"]
    if written_by != record.run_id:
        raise input_error(
            str(path),
            "evdepth.run_id",
            f"a checkpoint of the run {record.run_id} named by {Path(path).parent / RUN_FILE}",
            f"a checkpoint of run {written_by} (the folder holds two runs' files: resume is refused)",
        )


def _flat(values: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a.b": value}`` of nested mappings (lists and other values kept as they are)."""
    flat: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, Mapping):
            flat.update(_flat(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def _is_under(key: str, prefixes: Iterable[str]) -> bool:
    return any(key == p or key.startswith(f"{p}.") for p in prefixes)


def config_changes(
    saved: Mapping[str, Any], current: Mapping[str, Any], allowed: Iterable[str] = ()
) -> dict[str, tuple[Any, Any]]:
    """The keys whose value differs between two resolved configs (plain containers): ``{key: (saved,
    current)}``, a missing key as ``"<absent>"``; keys under :data:`RESUME_FREE_KEYS` or ``allowed`` are left
    out."""
    free = (*RESUME_FREE_KEYS, *allowed)
    old, new = _flat(saved), _flat(current)
    absent = "<absent>"
    return {
        key: (old.get(key, absent), new.get(key, absent))
        for key in sorted(old.keys() | new.keys())
        if not _is_under(key, free) and old.get(key, absent) != new.get(key, absent)
    }


def check_config_of(
    path: str | os.PathLike, ckpt: Mapping[str, Any], current: Mapping[str, Any], allowed: Iterable[str]
) -> dict[str, tuple[Any, Any]]:
    """A clear error naming every changed key if the resolved config ``current`` is not the one checkpoint
    ``ckpt`` (loaded from ``path``) was written with (:func:`config_changes`); returns the changes of the
    ``allowed`` keys (to be recorded), {} when the checkpoint records no config."""
    saved = (ckpt.get("evdepth") or {}).get("config")
    if saved is None:
        return {}
    changed = config_changes(saved, current, allowed)
    if changed:
        keys = ",".join(changed)
        raise input_error(
            str(path),
            "config",
            "the configuration of the run being resumed (pass its overrides again; to accept a change, "
            f"name the keys: resume_allow=[{keys}])",
            f"changed {describe_changes(changed)}",
        )
    return {k: v for k, v in config_changes(saved, current).items() if _is_under(k, allowed)}
