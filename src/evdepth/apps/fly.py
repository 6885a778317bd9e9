"""``evdepth-fly``: closed-loop obstacle avoidance in simulation (the paper's Figures 5 left and 6).

Examples::

    evdepth-fly experiment=fly_smoke                      # all four modes, tiny, a few minutes on 2 cores
    evdepth-fly ckpt=outputs/.../checkpoints/last.ckpt    # gt, pt, pt_ol, tfs: 10 flights each
    evdepth-fly modes=[gt] flights=3 duration=20          # GT depth only (no checkpoint needed)
    evdepth-fly -m controller.avoid_gain=0.5,1,2 modes=[gt] hydra/launcher=local_joblib   # a sweep

For each mode of ``modes`` (:mod:`evdepth.fly.modes`) it flies ``flights`` flights of ``duration`` s; flight
i is in the arena of seed ``seed + i`` in every mode (paired comparison). Outputs in the Hydra run dir:
``interventions.csv`` (every autonomous segment), ``summary.csv``, ``result.json``, ``figures/``
(``distance_between_interventions.png``, ``top_view_<mode>_<flight>.png``) and the first
``record.flights`` flights of each mode as sequence files ``flights/<mode>/flight_<seed>.h5``. MLflow
(``logger`` group): a parent run with the table, CSV and figures, and one child run per mode with its
metrics and top views; SIGTERM closes them KILLED, and runs left RUNNING by a killed process (``kill -9``)
are closed KILLED by the next study on the host (:mod:`evdepth.tracking.run_owner`). A run folder holding an
earlier study's outputs is refused. A bad config value or file exits with status 2 and one line naming it.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import hydra
import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from evdepth.apps.cli import cli_errors, stop_on_sigterm
from evdepth.atomic import atomic_path, write_csv_rows
from evdepth.checks import check_int, check_number, check_positive
from evdepth.components import build_backend, build_net
from evdepth.errors import EvdepthInputError, input_error
from evdepth.eval.protocol import EvalSettings
from evdepth.fly.arena import ArenaConfig, build_arena
from evdepth.fly.bootstrap import BootstrapConfig, RatioInterval, mode_ratios
from evdepth.fly.controller import ControllerConfig
from evdepth.fly.dynamics import DroneConfig
from evdepth.fly.flight import FlightRecord
from evdepth.fly.heldout import (
    CheckpointScorer,
    HeldOutConfig,
    ScoredCheckpoint,
    plot_disparity_rows,
    plot_heldout_curves,
    plot_steering,
)
from evdepth.fly.modes import MODES, check_modes, load_checkpoint_for, seeded_init
from evdepth.fly.perception import NetworkDepth
from evdepth.fly.pilot import PilotConfig
from evdepth.fly.report import (
    MODE_LABELS,
    ModeSummary,
    format_table,
    plot_distances,
    plot_top_view,
    summarise,
    write_segments,
)
from evdepth.fly.simulator import FlightSetup, PhaseTimes, fly
from evdepth.sim.config import SimConfig
from evdepth.train.curves import write_curve_csv
from evdepth.train.job_settings import learning_config
from evdepth.train.recurrent import NonFiniteError

SEGMENTS_FILE = "interventions.csv"
SUMMARY_FILE = "summary.csv"
RESULT_FILE = "result.json"
FIGURES = "figures"
FLIGHTS = "flights"
BOXPLOT = "distance_between_interventions.png"
CHECKPOINTS = "checkpoints"
HELDOUT_CURVES = "heldout_curves.png"  # Figure 5 (right)
HELDOUT_DISPARITY = "heldout_disparity.png"  # Figure 7
HELDOUT_STEERING = "heldout_steering.png"  # the controller's commands on the checkpoints' depth
#: Figure 7: rows of the first learning mode's checkpoints shown at most (step 0 and the last included).
DISPARITY_ROWS = 4
CALIBRATE = "calibrate"  # perception.depth_scale: measured on a calibration flight
#: The mode ratios with bootstrap intervals (numerator, denominator): the issue's goals.
COMPARISONS = (("pt", "tfs"), ("pt_ol", "pt"), ("gt", "tfs"), ("gt", "straight"), ("tfs", "straight"))


@dataclass
class ModeResult:
    """One mode's flights, its summary, its phase times and the simulated seconds per wall-clock second."""

    summary: ModeSummary
    records: list[FlightRecord]
    times: PhaseTimes
    sim_s_per_wall_s: float
    top_views: list[Path] = field(default_factory=list)
    heldout: list[ScoredCheckpoint] = field(default_factory=list)


def instantiate_section(section: DictConfig, key: str, expected: type):
    """The object of config ``section`` (``_target_`` + arguments; Hydra ``instantiate``), which must be an
    ``expected``; a bad value is the object's own one-line error, a bad target names ``key``."""
    try:
        built = hydra.utils.instantiate(section)
    except hydra.errors.InstantiationException as e:
        if isinstance(e.__cause__, EvdepthInputError):
            raise e.__cause__ from None
        raise input_error(key, "_target_", f"{expected.__name__} with these arguments", e) from e
    if not isinstance(built, expected):
        raise input_error(
            key, "_target_", f"a {expected.__module__}.{expected.__name__}", type(built).__name__
        )
    return built


def structured_section(section: DictConfig, key: str, expected: type):
    """The dataclass of the structured config ``section`` (``conf/__init__.py``), built by OmegaConf; a bad
    value is the dataclass's own one-line error, a section of another type names ``key``."""
    built = OmegaConf.to_object(section)
    if not isinstance(built, expected):
        raise input_error(key, key, f"a {expected.__module__}.{expected.__name__}", type(built).__name__)
    return built


def flight_setup(cfg: DictConfig, n_bins: int, depth_scale: float = 1.0) -> FlightSetup:
    """The settings every flight shares, validated (errors name the config key); ``depth_scale``: the
    network depth's scale to metres (``perception.depth_scale`` once resolved)."""
    bin_duration = check_positive("dataset.bin_duration", "bin_duration", cfg.dataset.bin_duration)
    warmup = check_number("warmup", "warmup", cfg.warmup, low=0.0)
    return FlightSetup(
        sim=SimConfig.from_mapping(
            OmegaConf.to_container(cfg.dataset.sim, resolve=True), source="dataset.sim"
        ),
        controller=structured_section(cfg.controller, "controller", ControllerConfig),
        drone=DroneConfig(**cfg.drone),
        pilot=structured_section(cfg.pilot, "pilot", PilotConfig),
        bin_duration=bin_duration,
        n_bins=n_bins,
        min_events=check_int(
            "dataset.min_events_per_bin", "min_events_per_bin", cfg.dataset.min_events_per_bin, low=0
        ),
        depth_scale=check_positive("perception.depth_scale", "depth_scale", depth_scale),
        check_every=check_int("perception.check_every", "check_every", cfg.perception.check_every, low=1),
        warmup_bins=round(warmup / bin_duration),
    )


def configured_depth_scale(cfg: DictConfig) -> float | None:
    """``perception.depth_scale`` as a number, or None for ``calibrate`` (errors name the key)."""
    value = cfg.perception.depth_scale
    if value == CALIBRATE:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise input_error("perception.depth_scale", "depth_scale", f"a number > 0 or {CALIBRATE!r}", value)
    return check_positive("perception.depth_scale", "depth_scale", float(value))


def arena_config(cfg: DictConfig) -> ArenaConfig:
    values = OmegaConf.to_container(cfg.arena, resolve=True)
    if isinstance(values.get("start"), list):
        values["start"] = tuple(values["start"])
    return ArenaConfig(**values)


def check_loop_rate(setup: FlightSetup, duration_bins: int) -> None:
    """Refuse settings the closed loop cannot fly: the controller and the pilot act once per bin, so the
    drone must not cover the pilot's safety distance within one bin (a speed of 1e6 m/s would also need
    millions of renders per bin), and the warm-up must leave some of the flight to fly autonomously."""
    per_bin = setup.drone.speed * setup.bin_duration
    if per_bin > setup.pilot.distance:
        raise input_error(
            "drone.speed",
            "speed",
            f"at most pilot.distance / dataset.bin_duration = {setup.pilot.distance / setup.bin_duration:g} "
            "m/s (the loop acts once per bin)",
            f"{setup.drone.speed:g} m/s, {per_bin:g} m per bin",
        )
    if setup.warmup_bins >= duration_bins:
        raise input_error(
            "warmup",
            "warmup",
            f"less than the flight's duration ({duration_bins * setup.bin_duration:g} s)",
            f"{setup.warmup_bins * setup.bin_duration:g} s",
        )


class FlightStudy:
    """The flights of one ``evdepth-fly`` job (module docstring)."""

    def __init__(self, cfg: DictConfig, run_dir: Path) -> None:
        self.cfg, self.run_dir = cfg, run_dir
        self.modes = check_modes(cfg.modes)
        self.flights = check_int("flights", "flights", cfg.flights, low=1)
        self.seed = check_int("seed", "seed", cfg.seed, low=0)
        self.height = check_int("dataset.height", "height", cfg.dataset.height, low=1)
        self.width = check_int("dataset.width", "width", cfg.dataset.width, low=1)

        bin_duration = check_positive("dataset.bin_duration", "bin_duration", cfg.dataset.bin_duration)

        def bins(key: str, seconds: object) -> int:
            """Bins of a duration [s] (at least one); ``key`` names it in errors."""
            return max(1, round(check_positive(key, "duration", seconds) / bin_duration))

        scale = configured_depth_scale(cfg)
        self.calibrating = scale is None and any(MODES[m].network for m in self.modes)
        self.setup = flight_setup(cfg, bins("duration", cfg.duration), 1.0 if scale is None else scale)
        check_loop_rate(self.setup, self.setup.n_bins)
        calibration = cfg.perception.calibration
        self.calibration_seed = check_int("perception.calibration.seed", "seed", calibration.seed, low=0)
        self.calibration_bins = bins("perception.calibration.duration", calibration.duration)
        self.arena_cfg = arena_config(cfg)
        self.keep = check_int("record.flights", "flights", cfg.record.flights, low=0, allow_none=True)
        self.top_views = check_int("plots.top_views", "top_views", cfg.plots.top_views, low=0)
        self.heldout = instantiate_section(cfg.heldout, "heldout", HeldOutConfig)
        self.test_file: Path | None = None
        bin_duration_s = self.setup.bin_duration
        self.heldout_bins = max(1, round(self.heldout.duration / bin_duration_s))
        learning = [m for m in self.modes if MODES[m].learns]
        self.backend = build_backend(cfg.backend, cfg.loss.motion) if learning else None
        self.learning = learning_config(cfg.online, cfg.loss, "online") if learning else None
        self.carry_over = bool(cfg.online.carry_over)
        self.asynchronous = cfg.online.asynchronous
        if not isinstance(self.asynchronous, bool):
            raise input_error("online.asynchronous", "asynchronous", "true or false", repr(self.asynchronous))
        self.random_checkpoint = cfg.ckpt is None and bool(cfg.allow_random_checkpoint)
        if self.calibrating and cfg.ckpt is None and not self.random_checkpoint:
            raise input_error(
                "perception.depth_scale",
                "depth_scale",
                f"a number when no ckpt is given ({CALIBRATE!r} flies the checkpoint's network)",
                CALIBRATE,
            )
        if any(MODES[m].checkpoint for m in self.modes):
            if self.random_checkpoint:
                print("evdepth-fly: no ckpt: pt and pt_ol fly a random network (allow_random_checkpoint)")
            else:  # refuse a bad checkpoint before any flight
                load_checkpoint_for(build_net(cfg.model), cfg.ckpt, self.height, self.width)

    def network(self, mode: str, seed: int, K) -> NetworkDepth | None:
        """The depth source of ``mode`` for the flight of ``seed`` (None: GT depth)."""
        spec = MODES[mode]
        if not spec.network:
            return None
        if spec.checkpoint and self.random_checkpoint:  # one random "checkpoint" for every flight
            net = seeded_init(lambda: build_net(self.cfg.model), self.seed)
        else:
            net = seeded_init(lambda: build_net(self.cfg.model), seed)
        if spec.checkpoint and not self.random_checkpoint:
            load_checkpoint_for(net, self.cfg.ckpt, self.height, self.width)
        learning = self.learning if spec.learns else None
        return NetworkDepth(net, K, self.backend, learning, self.setup.min_events, self.asynchronous)

    def calibrate(self) -> float | None:
        """Resolve ``perception.depth_scale: calibrate`` (None when there is nothing to calibrate): fly the
        checkpoint's network, frozen, in the arena of ``perception.calibration.seed`` (apart from the
        study's seeds) for ``perception.calibration.duration`` s and take the median of its per-frame
        median scales GT / prediction as the depth scale of every network mode. A monocular network's
        depth is known up to scale only; the controller's α is in 1/m, so a user flying a real drone would
        tune this one number once (or α) for the network, as this does from the simulator's GT."""
        if not self.calibrating:
            return None
        seed = self.calibration_seed
        arena = build_arena(self.setup.sim, self.arena_cfg, height=self.height, width=self.width, seed=seed)
        network = self.network("pt", seed, arena.K)
        setup = replace(self.setup, n_bins=self.calibration_bins, depth_scale=1.0)
        record = fly(arena, setup, network, mode="calibration", seed=seed, keep_data=False)
        if not record.depth_checks:
            raise input_error(
                "perception.calibration",
                "duration",
                f"a calibration flight with depth checks (one every {setup.check_every} bins)",
                f"{self.calibration_bins} bins without any",
            )
        scale = float(np.median([c.scale for c in record.depth_checks]))
        self.setup = replace(self.setup, depth_scale=scale)
        self.calibrating = False
        print(f"evdepth-fly: depth scale {scale:.4g} (calibration flight, arena seed {seed})", flush=True)
        return scale

    def record_test_flight(self) -> Path | None:
        """Record the held-out test flight (:mod:`evdepth.fly.heldout`) when a learning mode flies and
        ``heldout.enabled``; its sequence file is ``flights/test/flight_<seed>.h5``."""
        if not (self.heldout.enabled and any(MODES[m].learns for m in self.modes)):
            return None
        seed = self.heldout.seed
        arena = build_arena(self.setup.sim, self.arena_cfg, height=self.height, width=self.width, seed=seed)
        setup = replace(self.setup, n_bins=self.heldout_bins)
        record = fly(arena, setup, None, mode="test", seed=seed, keep_data=True)
        self.test_file = record.write(
            self.run_dir / FLIGHTS / "test" / f"flight_{seed:04d}.h5",
            arena.K,
            self.height,
            self.width,
            {"sim_config": asdict(self.setup.sim), "controller": asdict(self.setup.controller)},
            compression=self.cfg.record.compression,
        )
        print(
            f"evdepth-fly: test flight (arena seed {seed}, {self.heldout.duration:g} s) recorded", flush=True
        )
        return self.test_file

    def fly_mode(self, mode: str) -> ModeResult:
        records, times, wall = [], PhaseTimes(), 0.0
        top_views = []
        network = None
        scorer = None
        if self.test_file is not None and MODES[mode].learns:
            scorer = CheckpointScorer(
                self.test_file,
                self.backend,
                EvalSettings(
                    window=self.learning.window, base=self.learning.base, min_events=self.setup.min_events
                ),
                self.heldout,
                self.run_dir / CHECKPOINTS / mode,
                self.setup.controller,
                self.setup.depth_scale,
            )
        steps_before = 0  # learning steps of the mode's earlier flights
        scoring = [0.0]  # wall seconds of checkpoint scoring in the current flight

        def score_if_due() -> None:
            step = steps_before + network.stats.steps
            if scorer is not None and scorer.due(step):
                started = time.perf_counter()
                scorer.score(network.net, step)
                scoring[0] += time.perf_counter() - started

        for i in range(self.flights):
            seed = self.seed + i
            arena = build_arena(
                self.setup.sim, self.arena_cfg, height=self.height, width=self.width, seed=seed
            )
            if network is not None and self.carry_over and MODES[mode].learns:
                network.new_flight()  # the weights learned in the previous flights fly on
            else:
                network = self.network(mode, seed, arena.K)
            keep = self.keep is None or i < self.keep
            if i == 0 and scorer is not None:
                score_if_due()  # step 0: before any learning
            scoring[0] = 0.0
            started = time.perf_counter()
            record = fly(
                arena,
                self.setup,
                network,
                mode=mode,
                seed=seed,
                keep_data=keep,
                times=times,
                after_learning=score_if_due if scorer is not None else None,
                constant_depth=MODES[mode].constant,
            )
            wall += time.perf_counter() - started - scoring[0]
            steps_before += record.learning_steps
            if keep:
                record.write(
                    self.run_dir / FLIGHTS / mode / f"flight_{seed:04d}.h5",
                    arena.K,
                    self.height,
                    self.width,
                    {"sim_config": asdict(self.setup.sim), "controller": asdict(self.setup.controller)},
                    compression=self.cfg.record.compression,
                )
                record.events, record.depth, record.cam_pose = [], None, None
            if i < self.top_views:
                path = self.run_dir / FIGURES / f"top_view_{mode}_{seed:04d}.png"
                top_views.append(plot_top_view(path, arena, record, self.cfg.plots.dpi))
            records.append(record)
            print(
                f"[{mode}] flight {seed}: {len(record.interventions)} interventions, "
                f"{record.collisions} collisions, {record.autonomous_distance:.1f} m autonomous",
                flush=True,
            )
        simulated = self.flights * self.setup.n_bins * self.setup.bin_duration
        return ModeResult(
            summarise(mode, records),
            records,
            times,
            simulated / max(wall, 1e-9),
            top_views,
            [] if scorer is None else scorer.scored,
        )


def format_ratios(ratios: dict[str, dict[str, RatioInterval]]) -> str:
    """Console lines of the mode ratios with their bootstrap intervals (empty if none)."""
    lines = []
    for key, by in ratios.items():
        a, b = key.split("/")
        for name, v in by.items():
            shown = "-" if v.ratio is None else f"{v.ratio:.2f}"
            interval = "-" if v.low is None else f"[{v.low:.2f}, {v.high:.2f}]"
            lines.append(
                f"{MODE_LABELS.get(a, a)} / {MODE_LABELS.get(b, b)} {name}: {shown} "
                f"{v.confidence:.0%} {interval} ({v.flights} paired flights)"
            )
    return "".join(f"\n{line}" for line in lines)


def _mode_metrics(result: ModeResult) -> dict[str, float]:
    s = result.summary
    metrics = {
        "fly/interventions": s.interventions,
        "fly/interventions_obstacle": s.by_obstacle,
        "fly/interventions_wall": s.at_wall,
        "fly/interventions_corner": s.at_corner,
        "fly/collisions": s.collisions,
        "fly/autonomous_m": s.autonomous_m,
        "fly/sim_s_per_wall_s": result.sim_s_per_wall_s,
        "fly/learning_steps": s.learning_steps,
    }
    if s.median_m is not None:
        metrics["fly/median_distance_m"] = s.median_m
    if math.isfinite(s.per_intervention_m):
        metrics["fly/m_per_intervention"] = s.per_intervention_m
    for name in ("depth_abs_rel", "depth_abs_rel_flown", "depth_abs_rel_end", "depth_abs_rel_constant"):
        if getattr(s, name) is not None:
            metrics[f"fly/{name}"] = getattr(s, name)
    metrics |= {f"time/{k}_s": v for k, v in result.times.as_dict().items()}
    return metrics


def write_heldout(
    run_dir: Path, test_file: Path | None, results: dict[str, ModeResult], bin_duration: float, dpi: int
) -> list[Path]:
    """The held-out outputs of the learning modes: ``heldout_<mode>.csv`` (their checkpoints' points) and
    ``heldout_steering_<mode>.csv`` (their steering agreement), Figure 5 right (MAE and RSAT against
    learning steps, every learning mode), Figure 7 (the test bins' disparity: the first learning mode at up
    to :data:`DISPARITY_ROWS` of its checkpoints, step 0 and the last included, then every other learning
    mode at its last) and the steering figure (:func:`~evdepth.fly.heldout.plot_steering`, ``bin_duration``
    [s]); returns the figures."""
    scored = {m: r.heldout for m, r in results.items() if r.heldout}
    if test_file is None or not scored:
        return []
    for mode, checkpoints in scored.items():
        write_curve_csv([c.point for c in checkpoints], run_dir / f"heldout_{mode}.csv", label=mode)
    curves = {MODE_LABELS.get(m, m): [c.point for c in cs] for m, cs in scored.items()}
    figures = [plot_heldout_curves(run_dir / FIGURES / HELDOUT_CURVES, curves, dpi)]
    first, *others = scored
    shown = scored[first]
    picks = sorted({int(round(k)) for k in np.linspace(0, len(shown) - 1, min(DISPARITY_ROWS, len(shown)))})
    rows = [(f"{MODE_LABELS.get(first, first)}, step {shown[k].point.step}", shown[k].depth) for k in picks]
    rows += [
        (f"{MODE_LABELS.get(m, m)}, step {scored[m][-1].point.step}", scored[m][-1].depth) for m in others
    ]
    figures.append(plot_disparity_rows(run_dir / FIGURES / HELDOUT_DISPARITY, test_file, rows, dpi))
    for mode, checkpoints in scored.items():
        rows = [{"step": c.point.step} | asdict(c.steering) for c in checkpoints]
        write_csv_rows(run_dir / f"heldout_steering_{mode}.csv", list(rows[0]), rows)
    labelled = {MODE_LABELS.get(m, m): cs for m, cs in scored.items()}
    figures.append(plot_steering(run_dir / FIGURES / HELDOUT_STEERING, labelled, bin_duration, dpi))
    return figures


def _start_run(cfg: DictConfig, name: str, parent_id: str | None, tags: dict):
    """A run of the ``fly`` experiment owned by this process (:mod:`evdepth.tracking.run_owner`)."""
    from evdepth.tracking.mlflow_store import configure_http
    from evdepth.tracking.run_owner import owner_tags
    from evdepth.tracking.training_run import TrainingRun

    configure_http(cfg.logger)
    tags = {**tags, **owner_tags()}
    return TrainingRun.start(cfg.logger.tracking_uri, cfg.logger.experiment_name, name, parent_id, tags)


def check_fresh_run_dir(run_dir: Path) -> None:
    """Refuse a run folder that holds an earlier study's outputs: its flights and figures would mix with
    this one's (pick a new ``hydra.run.dir``, or remove the old outputs)."""
    earlier = [
        name
        for name in (RESULT_FILE, SEGMENTS_FILE, SUMMARY_FILE, FIGURES, FLIGHTS, CHECKPOINTS)
        if (run_dir / name).exists()
    ]
    if earlier:
        raise input_error(
            "hydra.run.dir",
            "hydra.run.dir",
            "a folder without an earlier evdepth-fly study's outputs",
            f"'{run_dir}' holds {', '.join(earlier)}",
        )


def run(cfg: DictConfig, run_dir: Path) -> dict[str, ModeResult]:
    """Fly every mode as configured; write the outputs and log them (module docstring)."""
    from evdepth.tracking.run_lifecycle import finishing

    check_fresh_run_dir(run_dir)
    if cfg.threads is not None:
        torch.set_num_threads(check_int("threads", "threads", cfg.threads, low=1))
    study = FlightStudy(cfg, run_dir)
    calibrated = study.calibrate()
    study.record_test_flight()
    parent = None
    if cfg.logger.enabled:
        from evdepth.tracking.run_owner import close_abandoned_runs
        from evdepth.tracking.sweep import sweep_parent

        sweep = sweep_parent()
        name = cfg.logger.run_name or f"fly-{'-'.join(study.modes)}"
        parent = _start_run(cfg, name, sweep.run_id if sweep else None, {"evdepth.role": "fly"})
        closed = close_abandoned_runs(parent.client, parent.record.experiment_id)
        if closed:
            print(
                f"evdepth-fly: marked KILLED {len(closed)} run(s) left RUNNING by dead processes: "
                + ", ".join(closed),
                flush=True,
            )
        parent.log_config(cfg)
        parent.log_metrics({"fly/depth_scale": study.setup.depth_scale})
    results: dict[str, ModeResult] = {}
    with finishing(parent):
        for mode in study.modes:
            child = None
            if parent is not None:
                child = _start_run(cfg, mode, parent.run_id, {"evdepth.role": "fly", "evdepth.mode": mode})
            with finishing(child):
                results[mode] = study.fly_mode(mode)
                if child is not None:
                    child.log_metrics(_mode_metrics(results[mode]))
                    for path in results[mode].top_views:
                        child.log_artifact(path, FIGURES)
        records = [r for result in results.values() for r in result.records]
        segments = write_segments(run_dir / SEGMENTS_FILE, records)
        summaries = [result.summary for result in results.values()]
        summary = write_csv_rows(
            run_dir / SUMMARY_FILE, list(summaries[0].as_row()), [s.as_row() for s in summaries]
        )
        bootstrap = instantiate_section(cfg.bootstrap, "bootstrap", BootstrapConfig)
        ratios = mode_ratios({m: r.records for m, r in results.items()}, COMPARISONS, bootstrap)
        boxplot = plot_distances(
            run_dir / FIGURES / BOXPLOT, {m: r.records for m, r in results.items()}, cfg.plots.dpi
        )
        heldout_figures = write_heldout(
            run_dir, study.test_file, results, study.setup.bin_duration, cfg.plots.dpi
        )
        document = {
            "modes": {
                m: r.summary.as_row() | {"sim_s_per_wall_s": r.sim_s_per_wall_s} for m, r in results.items()
            },
            "times_s": {m: r.times.as_dict() for m, r in results.items()},
            "depth_scale": study.setup.depth_scale,
            "heldout": {
                m: [asdict(c.point) | {"steering": asdict(c.steering)} for c in r.heldout]
                for m, r in results.items()
                if r.heldout
            },
            "depth_scale_calibrated": calibrated is not None,
            "ratios": {k: {name: v.as_dict() for name, v in by.items()} for k, by in ratios.items()},
            "table": format_table(summaries) + format_ratios(ratios),
            "config": OmegaConf.to_container(cfg, resolve=True),
        }
        with atomic_path(run_dir / RESULT_FILE) as tmp:
            tmp.write_text(json.dumps(document, indent=2, default=str))
        if parent is not None:
            for mode, result in results.items():
                parent.log_metrics(
                    {f"{mode}/{k.split('/', 1)[1]}": v for k, v in _mode_metrics(result).items()}
                )
            for path in (segments, summary, run_dir / RESULT_FILE):
                parent.log_artifact(path)
            parent.log_metrics(
                {
                    f"ratio/{k.replace('/', '_over_')}/{name}{suffix}": value
                    for k, by in ratios.items()
                    for name, v in by.items()
                    for suffix, value in (("", v.ratio), ("_low", v.low), ("_high", v.high))
                    if value is not None and math.isfinite(value)
                }
            )
            parent.log_artifact(boxplot, FIGURES)
            for path in heldout_figures:
                parent.log_artifact(path, FIGURES)
            parent.log_text(document["table"], "table.txt")
    return results


@hydra.main(version_base="1.3", config_path="pkg://evdepth.conf", config_name="fly")
def main(cfg: DictConfig) -> None:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    with cli_errors("evdepth-fly", {NonFiniteError: 1}), stop_on_sigterm():
        run(cfg, run_dir)
    print(json.loads((run_dir / RESULT_FILE).read_text())["table"])
    print(f"results: {run_dir}")


if __name__ == "__main__":
    main()
