"""The held-out protocol of a training run: which data its evaluation scores and how (docs/design.md §8).

A training run's own held-out evaluation (``evdepth-train``, :func:`evdepth.train.stages.evaluate_stage`)
and ``evdepth-eval`` of its checkpoint must score the same sequences with the same settings. Both read
them from the run's resolved config with :func:`run_protocol` (the config as plain containers, as the
checkpoints record it under ``checkpoint["evdepth"]["config"]`` and MLflow as ``config.yaml``), and both
pass :meth:`HeldOutProtocol.evaluate_arguments` to :func:`~evdepth.eval.evaluate.evaluate_sequences`.
The loss window is the one the network learned with, ``loss.window`` / ``loss.base``.

Plain mappings only: no hydra, mlflow or lightning here (docs/design.md §1.4).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from evdepth.errors import input_error
from evdepth.events.bin_time import MIN_EVENTS_PER_BIN

#: The schedule modules that write checkpoints (``checkpoint["evdepth"]["schedule"]``).
OFFLINE_SCHEDULE = "OfflineSchedule"
ONLINE_SCHEDULE = "OnlineSchedule"


@dataclass(frozen=True)
class HeldOutProtocol:
    """One held-out evaluation: the data (``split`` of ``dataset``, its first ``sequences``; None: all) and
    the settings its figures depend on (bins per sequence, the CM loss window of ``window`` bins and
    ``base`` bins, the empty-bin threshold of the dataset)."""

    dataset: Mapping[str, Any]
    split: str
    sequences: int | None
    max_bins: int | None
    window: int
    base: int

    @property
    def min_events(self) -> int:
        """The dataset's empty-bin threshold (``min_events_per_bin``, events per bin)."""
        return int(self.dataset.get("min_events_per_bin", MIN_EVENTS_PER_BIN))

    def evaluate_arguments(self) -> dict[str, Any]:
        """The keyword arguments of :func:`~evdepth.eval.evaluate.evaluate_sequences` this protocol sets."""
        return {
            "window": self.window,
            "base": self.base,
            "max_bins": self.max_bins,
            "min_events": self.min_events,
        }


def _section(values: Mapping[str, Any], key: str, source: str) -> Any:
    """``values[a][b]...`` of the dotted ``key``, or a clear error naming ``source`` and the key."""
    found: Any = values
    for part in key.split("."):
        if not isinstance(found, Mapping) or part not in found:
            raise input_error(source, key, "the key in the training run's recorded config", "missing")
        found = found[part]
    return found


def run_protocol(
    train_cfg: Mapping[str, Any], schedule: str | None = OFFLINE_SCHEDULE, source: str = "training config"
) -> HeldOutProtocol:
    """The held-out evaluation of the training run whose resolved config is ``train_cfg``.

    ``schedule``: the schedule module that wrote the checkpoint being evaluated. An offline stage (and None,
    nothing known) is scored as ``evaluate.{split, sequences, max_bins}`` of ``dataset``; an online stage as
    its held-out curve, ``schedule.heldout.{split, sequences, max_bins}`` of the streamed dataset
    (``schedule.stream_dataset`` of a ``pretrain_online`` job, else ``dataset``). ``source`` names the
    config in errors (a key missing from it).
    """
    kind = _section(train_cfg, "schedule.kind", source)
    if schedule == ONLINE_SCHEDULE:
        held = "schedule.heldout"
        dataset_key = "schedule.stream_dataset" if kind == "pretrain_online" else "dataset"
    else:
        held, dataset_key = "evaluate", "dataset"
    return HeldOutProtocol(
        dataset=_section(train_cfg, dataset_key, source),
        split=_section(train_cfg, f"{held}.split", source),
        sequences=_section(train_cfg, f"{held}.sequences", source),
        max_bins=_section(train_cfg, f"{held}.max_bins", source),
        window=_section(train_cfg, "loss.window", source),
        base=_section(train_cfg, "loss.base", source),
    )
