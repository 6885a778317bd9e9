"""The held-out protocol of a training run: which data its evaluation scores and how (docs/design.md §8).

A training run's own held-out evaluation (``evdepth-train``, :func:`evdepth.train.stages.evaluate_stage`)
and ``evdepth-eval`` of its checkpoint must score the same sequences with the same settings. Both read
them from the run's resolved config with :func:`run_protocol` (the config as plain containers, as the
checkpoints record it under ``checkpoint["evdepth"]["config"]`` and MLflow as ``config.yaml``), and both
pass its :meth:`HeldOutProtocol.settings` to :func:`~evdepth.eval.evaluate.evaluate_sequences`.
The loss window is the one the network learned with, ``loss.window`` / ``loss.base``.

:class:`EvalSettings` is how an evaluation scores (the loss window, bins, empty-bin threshold, pictures,
depth cutoffs, disparity modes): one frozen value, built from the config sections by
:meth:`HeldOutProtocol.settings` (the settings the figures depend on, read once by :func:`run_protocol`,
:func:`section_protocol` or ``evdepth-eval``'s :func:`~evdepth.apps.eval_config.eval_settings`), the rest
of the caller's sections given as its arguments.

Plain mappings only: no hydra, mlflow or lightning here (docs/design.md §1.4).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from evdepth.checks import check_int
from evdepth.errors import input_error
from evdepth.eval.depth_metrics import DEFAULT_CUTOFFS
from evdepth.eval.disparity_metrics import ScaleGrid
from evdepth.events.bin_time import MIN_EVENTS_PER_BIN

#: The schedule modules that write checkpoints (``checkpoint["evdepth"]["schedule"]``).
OFFLINE_SCHEDULE = "OfflineSchedule"
ONLINE_SCHEDULE = "OnlineSchedule"


@dataclass(frozen=True)
class EvalSettings:
    """How :func:`~evdepth.eval.evaluate.evaluate_sequences` scores (its module docstring).

    Attributes:
        window: T, bins per loss window (CM loss, RSAT): ``loss.window``.
        base: CM loss base (half-width in bins of an event's references, docs/design.md §3): ``loss.base``.
        max_bins: evaluate only the first ``max_bins`` bins of each sequence (None = all).
        min_events: empty-bin threshold (docs/design.md §2), the dataset's ``min_events_per_bin``.
        image_every: images for windows k // 2, k // 2 + k, ... of each sequence, k = ``image_every`` (the
            last complete window if a sequence has fewer than k // 2 + 1; None = no images) ...
        max_image_windows: ... for at most this many windows in all.
        cutoffs, max_depth: see :func:`~evdepth.eval.depth_metrics.depth_metrics` (cutoffs [m], GT beyond
            ``max_depth`` [m] ignored; None: none).
        focal_baseline: focal length [px] x stereo baseline [m] of every file; None: each file's provenance
            attribute ``focal_baseline`` where it has one. Where known, every depth frame is also scored in
            the disparity domain (:class:`~evdepth.eval.disparity_metrics.DisparityAccumulator`, keys
            ``disp_*``) in the ``disparity_scales`` ("median", "approx" with ``disparity_ratio``, "best" over
            ``best_grid``).
        city_scales: {sequence-name prefix: fixed disparity factor}; None: no per-city row.

    Raises:
        EvdepthInputError: an integer setting out of range (named ``evaluate_sequences``).
    """

    window: int
    base: int
    max_bins: int | None = None
    min_events: int = MIN_EVENTS_PER_BIN
    image_every: int | None = None
    max_image_windows: int = 4
    cutoffs: tuple[float, ...] = DEFAULT_CUTOFFS
    max_depth: float | None = None
    focal_baseline: float | None = None
    disparity_scales: tuple[str, ...] = ("median",)
    disparity_ratio: float | None = None
    best_grid: ScaleGrid | None = None
    city_scales: Mapping[str, float] | None = None

    def __post_init__(self) -> None:
        source = "evaluate_sequences"
        check_int(source, "window", self.window, low=1)
        check_int(source, "base", self.base, low=1)
        check_int(source, "max_bins", self.max_bins, low=1, allow_none=True)
        check_int(source, "min_events", self.min_events, low=0)
        check_int(source, "image_every", self.image_every, low=1, allow_none=True)
        check_int(source, "max_image_windows", self.max_image_windows, low=0)
        object.__setattr__(self, "cutoffs", tuple(float(c) for c in self.cutoffs))
        object.__setattr__(self, "disparity_scales", tuple(str(s) for s in self.disparity_scales))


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

    def settings(self, **how: Any) -> EvalSettings:
        """The :class:`EvalSettings` of this protocol (window, base, max_bins, min_events), with ``how``
        (its other fields, e.g. ``image_every``) as the caller's config sections set them."""
        return EvalSettings(
            window=self.window, base=self.base, max_bins=self.max_bins, min_events=self.min_events, **how
        )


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
    return section_protocol(train_cfg, held, dataset_key, source)


def section_protocol(
    train_cfg: Mapping[str, Any], held: str, dataset_key: str = "dataset", source: str = "training config"
) -> HeldOutProtocol:
    """The held-out evaluation of the section ``held`` (dotted key of its ``split``, ``sequences``,
    ``max_bins``, e.g. ``evaluate.curve``) of the dataset at ``dataset_key``, with the loss window of
    ``train_cfg`` (:func:`run_protocol` picks the section of a schedule)."""
    return HeldOutProtocol(
        dataset=_section(train_cfg, dataset_key, source),
        split=_section(train_cfg, f"{held}.split", source),
        sequences=_section(train_cfg, f"{held}.sequences", source),
        max_bins=_section(train_cfg, f"{held}.max_bins", source),
        window=_section(train_cfg, "loss.window", source),
        base=_section(train_cfg, "loss.base", source),
    )
