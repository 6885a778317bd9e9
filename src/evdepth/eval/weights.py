"""The one loader of network weights: from a Lightning checkpoint or a plain state_dict file.

Every reader of weights goes through :func:`load_weights` (or :func:`read_state_dict` and
:func:`apply_weights`): evaluation, inference, the flight study, and training's start from a pre-trained
checkpoint and its resume checks (:mod:`evdepth.train.stages`, :mod:`evdepth.train.online`).

A Lightning checkpoint of ``evdepth-train`` is a dict whose ``state_dict`` holds the network under the
prefix ``net.`` (the schedule's ``self.net``); a plain file is the network's own ``state_dict()`` (keys
without prefix), e.g. ``torch.save(net.state_dict(), path)``. Either way every key and shape must match
the network exactly: the error names the first key that does not, with both shapes.

Every file is unpickled with ``torch.load(weights_only=True)`` (:func:`load_torch_file`): tensors and
plain values (dicts, lists, tuples, strings, numbers, None) only. evdepth's own checkpoints store nothing
else (their RNG states, configs and stream positions are tensors and plain containers), so no type is
added to torch's allow-list: a file whose pickle asks for anything more — a class, or a function such as
``os.system`` — is refused before any of it runs. Loading a checkpoint therefore never executes code,
whoever wrote it (an artifact on a shared tracking server, a downloaded file).
"""

from __future__ import annotations

import os
import pickle
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from evdepth.errors import input_error

#: Prefix of the network's keys in a training checkpoint's ``state_dict``.
NET_PREFIX = "net."


@dataclass
class StoredWeights:
    """Network weights read from a file: ``weights`` (keys without prefix, CPU tensors) and, for a Lightning
    checkpoint, its ``global_step`` and ``epoch`` (None for a plain state_dict) and, for one of
    ``evdepth-train``, what it records about its job (``checkpoint["evdepth"]``: ``schedule``, ``run_id``,
    ``config`` — the job's resolved config as plain containers; None otherwise)."""

    weights: dict[str, torch.Tensor]
    global_step: int | None = None
    epoch: int | None = None
    record: dict | None = None


def _unsafe_globals(path: Path) -> list[str]:
    """The globals (``module.name``) the pickle of ``path`` needs beyond torch's allow-list; [] if unknown."""
    try:
        return torch.serialization.get_unsafe_globals_in_checkpoint(path)
    except Exception:  # not a torch archive at all: the load error says more
        return []


def load_torch_file(path: str | os.PathLike) -> object:
    """What ``torch.save`` wrote to ``path`` (tensors on CPU), unpickled with ``weights_only=True``.

    Raises:
        EvdepthInputError: naming the file — a pickle that needs other types or functions (they are
            named; nothing of the file ran), or a file torch cannot read.
    """
    path = Path(path)
    source = str(path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises many exception types for a corrupt or foreign file
        unsafe = _unsafe_globals(path) if isinstance(e, pickle.UnpicklingError) else []
        if unsafe:
            raise input_error(
                source,
                "checkpoint",
                "tensors and plain values only (checkpoints are loaded with weights_only=True)",
                f"a pickle that needs {unsafe}: refused, nothing of it was run",
            ) from e
        first_line = next((line for line in str(e).splitlines() if line.strip()), "")
        raise input_error(
            source,
            "ckpt",
            "a checkpoint written by torch.save",
            f"unreadable ({type(e).__name__}: {first_line})",
        ) from e


def first_non_finite(weights: Mapping[str, object]) -> tuple[str, int] | None:
    """(key, count of NaN / inf values) of the first floating-point tensor of ``weights`` holding any; None
    when every weight is finite."""
    for key, value in weights.items():
        if torch.is_tensor(value) and value.is_floating_point():
            finite = torch.isfinite(value)
            if not bool(finite.all()):
                return key, int((~finite).sum())
    return None


def refuse_non_finite_weights(source: str, weights: Mapping[str, object]) -> None:
    """Refuse weights holding NaN or inf: a network with them predicts NaN everywhere, which downstream
    code (metrics, the flight controller) would otherwise take for a prediction.

    Raises:
        EvdepthInputError: naming ``source``, the first such tensor and how many of its values are bad.
    """
    found = first_non_finite(weights)
    if found is not None:
        key, bad = found
        size = weights[key].numel()
        raise input_error(source, key, "finite weights", f"{bad} of {size} values are NaN or inf")


def read_state_dict(
    path: str | os.PathLike, prefix: str = NET_PREFIX, checkpoint: object | None = None
) -> StoredWeights:
    """The network weights stored in ``path`` (CPU tensors, keys without ``prefix``).

    ``checkpoint``: what the file holds, when the caller has read it already (:func:`load_torch_file`, e.g.
    to check a resume): it is checked as the file's content and the file is not read again.

    Raises:
        EvdepthInputError: missing or unreadable file, a pickle that needs more than tensors and plain values
            (:func:`load_torch_file`), no tensors under ``prefix`` / at top level, or a weight holding NaN or
            inf (:func:`refuse_non_finite_weights`).
    """
    path = Path(path).expanduser()
    source = str(path)
    if checkpoint is None:
        if not path.is_file():
            raise input_error(
                source, "ckpt", "an existing checkpoint file (.ckpt or state_dict .pt)", "no such file"
            )
        checkpoint = load_torch_file(path)
    obj = checkpoint
    if isinstance(obj, Mapping) and isinstance(obj.get("state_dict"), Mapping):
        state = obj["state_dict"]
        weights = {k[len(prefix) :]: v for k, v in state.items() if k.startswith(prefix)}
        if not weights:
            raise input_error(
                source,
                "state_dict",
                f"network weights under the prefix '{prefix}'",
                f"keys {sorted(state)[:5]}",
            )
        refuse_non_finite_weights(source, weights)
        step, epoch, record = obj.get("global_step"), obj.get("epoch"), obj.get("evdepth")
        return StoredWeights(
            weights,
            None if step is None else int(step),
            None if epoch is None else int(epoch),
            dict(record) if isinstance(record, Mapping) else None,
        )
    elif isinstance(obj, Mapping) and obj and all(isinstance(v, torch.Tensor) for v in obj.values()):
        weights = dict(obj)
        if all(k.startswith(prefix) for k in weights):  # a schedule's state_dict saved on its own
            weights = {k[len(prefix) :]: v for k, v in weights.items()}
    else:
        found = f"keys {sorted(map(str, obj))[:5]}" if isinstance(obj, Mapping) else type(obj).__name__
        raise input_error(
            source, "ckpt", "a Lightning checkpoint (with 'state_dict') or a plain state_dict", found
        )
    refuse_non_finite_weights(source, weights)
    return StoredWeights(weights)


def load_weights(
    net: nn.Module, path: str | os.PathLike, prefix: str = NET_PREFIX, checkpoint: object | None = None
) -> StoredWeights:
    """Load the weights of ``path`` into ``net`` (in place), checking keys and shapes; returns what was read.

    ``checkpoint``: the file's content if already read (see :func:`read_state_dict`).

    Raises:
        EvdepthInputError: see :func:`read_state_dict`; a key missing from the file or not in the network,
            or a tensor whose shape differs (the message names the file, the key and both shapes).
    """
    stored = read_state_dict(path, prefix, checkpoint)
    apply_weights(net, stored, str(Path(path).expanduser()))
    return stored


def apply_weights(net: nn.Module, stored: StoredWeights, source: str) -> None:
    """Load weights read by :func:`read_state_dict` (from the file ``source``) into ``net``, in place.

    Raises:
        EvdepthInputError: as :func:`load_weights`.
    """
    weights = stored.weights
    expected = net.state_dict()
    for key, value in expected.items():
        if key not in weights:
            raise input_error(
                source,
                key,
                f"a tensor of shape {tuple(value.shape)} for {type(net).__name__}",
                "missing from the checkpoint",
            )
        if tuple(weights[key].shape) != tuple(value.shape):
            expected_shape = f"shape {tuple(value.shape)} (the configured {type(net).__name__})"
            found_shape = f"shape {tuple(weights[key].shape)} in the checkpoint"
            raise input_error(source, key, expected_shape, found_shape)
    extra = [k for k in weights if k not in expected]
    if extra:
        raise input_error(
            source,
            extra[0],
            f"only keys of {type(net).__name__}",
            f"unexpected key (and {len(extra) - 1} more)",
        )
    net.load_state_dict(weights)
