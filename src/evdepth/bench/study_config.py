"""Plain-dataclass settings of the speed study (built from the Hydra config or from a script's arguments).

Kept free of hydra and omegaconf so that a bare PyTorch machine can run the study
(``jobs/gpu_speed_study.py``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from evdepth.bench.timing import TimingPolicy
from evdepth.errors import input_error

#: Events per bin of the paper's speed study.
PAPER_EVENTS_PER_BIN: tuple[int, ...] = (1, 10, 100, 1_000, 10_000, 100_000, 1_000_000)


def _default_caps() -> dict[str, dict[str, int]]:
    # The naive backend's time and memory grow linearly with the events (its backward materialises a
    # flows-sized gradient for every scalar flow sample), and on CUDA every scalar op is a kernel launch, so
    # it stops early, earliest on CUDA; the batched backend's memory grows with the events times the
    # references, so it stops below the largest size on CPU. (Figures: docs/benchmarks.md §5.)
    return {
        "cpu": {"naive": 1000, "batched": 100_000, "kernel": 1_000_000},
        "cuda": {"naive": 10, "batched": 1_000_000, "kernel": 1_000_000},
    }


@dataclass(frozen=True)
class CMStudyConfig:
    """The grid of the CM-op study: backends x events per bin x devices, on one input geometry.

    ``events_per_bin`` counts event slots per bin, padding included; ``cuda`` cases are skipped (and listed)
    where no GPU is usable. ``max_events_per_bin[device][backend]`` caps the sizes a backend runs at on a
    device (cases above it are skipped and listed); ``base`` None means T (the paper's protocol: every event
    reaches every reference). ``padding_fraction`` of each bin's slots are padding events at (-1, -1),
    outside the image: the batched backend warps and splats them like real events, the kernel skips them
    (docs/design.md §3.1). The flows are random and smooth, uniform in [-``max_flow``, ``max_flow``] px/bin,
    upsampled from a ``flow_grid`` x ``flow_grid`` grid.
    """

    backend: tuple[str, ...] = ("naive", "batched", "kernel")
    events_per_bin: tuple[int, ...] = PAPER_EVENTS_PER_BIN
    device: tuple[str, ...] = ("cpu", "cuda")
    batch_size: int = 1
    num_bins: int = 10
    height: int = 128
    width: int = 128
    base: int | None = None
    padding_fraction: float = 0.1
    max_flow: float = 2.0
    flow_grid: int = 4
    seed: int = 0
    motion: str = "iterative"
    max_events_per_bin: Mapping[str, Mapping[str, int]] = field(default_factory=_default_caps)

    @property
    def resolved_base(self) -> int:
        return self.num_bins if self.base is None else self.base


@dataclass(frozen=True)
class PipelineConfig:
    """One online learning step (docs/design.md §7): T forwards, flows, CM + geometric loss, backward, Adam.

    ``focal_px`` None means ``0.75 * width`` (a plausible rectified focal length; the timing does not
    depend on it). Events are real events only by default (``padding_fraction`` 0): a stream has no
    padding; the batched backend still pads every bin to the fullest one internally.
    """

    enabled: bool = True
    backend: tuple[str, ...] = ("batched", "kernel")
    events_per_bin: tuple[int, ...] = (10_000,)
    device: tuple[str, ...] = ("cpu", "cuda")
    batch_size: int = 1
    num_bins: int = 10
    height: int = 128
    width: int = 160
    base: int = 5
    padding_fraction: float = 0.0
    lr: float = 1e-5
    fused_adam: bool = True
    grad_clip: float = 1.0
    geo_weight: float = 0.05
    geo_direction: str = "later_to_earlier"
    focal_px: float | None = None
    seed: int = 0
    motion: str = "iterative"


@dataclass(frozen=True)
class StudyConfig:
    """Everything one study run needs; its defaults are those of ``evdepth-bench`` (``conf/bench.yaml`` holds
    what the app changes: ``timing.budget_s``, ``backend_timing``, the pipeline's loss and optimiser).

    ``threads`` None means all CPUs available to the process. ``isolate_cpu`` runs every CPU case in a fresh
    process (required for the honest RSS-based memory figures); ``case_timeout_s`` bounds each such process.
    ``backend_timing[backend]`` overrides fields of ``timing`` for one backend (e.g. fewer calls of the
    naive backend, by far the slowest at its largest sizes); see :meth:`timing_for`.
    """

    cm: CMStudyConfig = field(default_factory=CMStudyConfig)
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    timing: TimingPolicy = field(default_factory=TimingPolicy)
    backend_timing: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    threads: int | None = None
    isolate_cpu: bool = True
    isolate_cuda: bool = False
    case_timeout_s: float = 3600.0

    def __post_init__(self) -> None:
        for backend, values in self.backend_timing.items():
            if not isinstance(values, Mapping):
                raise input_error(
                    f"bench.backend_timing.{backend}", backend, "a mapping of timing fields", repr(values)
                )
            self.timing_for(backend)  # unknown keys or bad values fail here, not in the middle of a study

    def timing_for(self, backend: str) -> TimingPolicy:
        """The timing policy of ``backend``: ``timing`` with that backend's ``backend_timing`` fields."""
        values = {**dataclasses.asdict(self.timing), **dict(self.backend_timing.get(backend, {}))}
        return _build(TimingPolicy, values, f"bench.backend_timing.{backend}")


def _build(cls: type, values: Mapping[str, Any], source: str) -> Any:
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise input_error(source, unknown[0], f"one of {sorted(names)}", "an unknown key")
    kwargs = {}
    for key, value in values.items():
        if isinstance(value, list):
            value = tuple(value)
        elif (
            isinstance(value, (str, int))
            and names[key].type.startswith("tuple[")
            and not isinstance(value, bool)
        ):
            value = (value,)  # a single value where a list is expected (e.g. a multirun override)
        kwargs[key] = value
    return cls(**kwargs)


_STUDY_KEYS = ("backend_timing", "threads", "isolate_cpu", "isolate_cuda", "case_timeout_s")


def study_config_from_dict(values: Mapping[str, Any], source: str = "bench") -> StudyConfig:
    """Build a :class:`StudyConfig` from the layout of ``conf/bench.yaml``'s ``bench`` node (plain dicts).

    Top-level keys are the CM grid (:class:`CMStudyConfig` fields: ``backend``, ``events_per_bin``,
    ``device``, ...) and :data:`_STUDY_KEYS`; ``timing`` and ``pipeline`` are nested. A single value where a
    list is expected (``bench.backend=kernel``, as a multirun sweep sets it) is a one-element list.
    """
    values = dict(values)
    timing = _build(TimingPolicy, dict(values.pop("timing", {})), f"{source}.timing")
    pipeline = _build(PipelineConfig, dict(values.pop("pipeline", {})), f"{source}.pipeline")
    study = {k: values.pop(k) for k in _STUDY_KEYS if k in values}
    cm = _build(CMStudyConfig, values, source)
    return StudyConfig(cm=cm, pipeline=pipeline, timing=timing, **study)


def study_config_to_dict(config: StudyConfig) -> dict[str, Any]:
    """The ``bench`` layout (JSON-serialisable) of ``config``; inverse of :func:`study_config_from_dict`."""
    out = dataclasses.asdict(config.cm)
    out["timing"] = dataclasses.asdict(config.timing)
    out["pipeline"] = dataclasses.asdict(config.pipeline)
    out.update({k: getattr(config, k) for k in _STUDY_KEYS})
    out["backend_timing"] = {b: dict(v) for b, v in config.backend_timing.items()}
    return out
