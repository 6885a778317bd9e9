"""The closed-loop flight: camera, events, depth, controller and safety pilot, one bin at a time.

Per bin j = 0 … n−1 (``bin_duration`` each, the drone starting at rest in yaw at the arena's start; in the
first ``warmup_bins`` bins it flies straight whatever the controller says, the depth source already running,
so that a recurrent network has seen events before it steers; those bins count for no autonomous segment):

1. the drone flies bin j under the yaw-rate command decided at the end of bin j − 1 (0 in bin 0), through
   the first-order response of :mod:`evdepth.fly.dynamics`, at constant speed and height;
2. the event camera renders the view along that actually flown path and emits the bin's events
   (:class:`~evdepth.fly.event_camera.EventCamera`, the project's ESIM rule; not run when steering by GT
   without recording the flight, where nothing reads them);
3. the GT z-depth at the bin's end edge is rendered where needed (mode ``gt`` steers by it, a recorded
   flight keeps it, a depth check compares with it);
4. the depth source gives the depth at the end of bin j: GT, one constant depth (``constant_depth``: the
   controller commands nothing), or the network on the bin's count frame
   (hidden state carried; online learning every T bins, serially or in a background thread with a one-step
   lag, :mod:`evdepth.fly.perception`) times the
   configured ``depth_scale`` (a monocular network's depth has no metric scale; the controller's α is
   in 1/m); every ``check_every`` bins the network's depth is compared with the GT (:class:`DepthCheck`);
5. the controller turns it into ψ̇ (right positive, :mod:`evdepth.fly.controller`), the world command −ψ̇;
6. the safety pilot checks the GT geometry ahead and may override it (:mod:`evdepth.fly.pilot`).

The wall-clock time of each phase is summed in :class:`PhaseTimes` (the speed benchmark's split); with
asynchronous learning the ``learning`` phase is the loop's wait for the background step and the hand-over
of the window, the step itself overlapping the next window's phases.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from evdepth.eval.depth_metrics import median_scale
from evdepth.events.bin_time import is_empty_bin
from evdepth.events.frames import count_frame
from evdepth.fly.arena import Arena
from evdepth.fly.controller import ControllerConfig, yaw_rate_command
from evdepth.fly.dynamics import DroneConfig, DroneState, Step, camera_pose
from evdepth.fly.event_camera import EventCamera
from evdepth.fly.flight import ENDED_BY_END, ENDED_BY_INTERVENTION, DepthCheck, FlightRecord, Segment
from evdepth.fly.perception import NetworkDepth
from evdepth.fly.pilot import PilotConfig, SafetyPilot
from evdepth.sim.camera import RayGrid
from evdepth.sim.config import SimConfig


@dataclass
class PhaseTimes:
    """Wall-clock seconds per phase of the loop (module docstring); ``esim`` excludes its renders,
    ``gt_depth`` holds the GT depth renders and the depth checks."""

    render: float = 0.0
    esim: float = 0.0
    gt_depth: float = 0.0
    network: float = 0.0
    learning: float = 0.0
    controller: float = 0.0
    pilot: float = 0.0

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    def add(self, other: PhaseTimes) -> None:
        for name, value in other.as_dict().items():
            setattr(self, name, getattr(self, name) + value)


@dataclass(frozen=True)
class FlightSetup:
    """What every flight of a run shares: simulator, controller, drone and pilot settings, the bins."""

    sim: SimConfig
    controller: ControllerConfig
    drone: DroneConfig
    pilot: PilotConfig
    bin_duration: float
    n_bins: int
    min_events: int = 10
    depth_scale: float = 1.0
    check_every: int = 5
    warmup_bins: int = 0


def check_depth(j: int, pred: np.ndarray, gt: np.ndarray, depth_scale: float) -> DepthCheck | None:
    """:class:`DepthCheck` of the raw network depth ``pred`` (H, W) against ``gt`` (H, W) [m] (0 = no GT);
    None where no pixel has GT and a positive prediction."""
    valid = (gt > 0) & np.isfinite(pred) & (pred > 0)
    if not np.any(valid):
        return None
    scale = median_scale(pred, gt, valid)  # the evaluation's per-frame scale (docs/design.md §8)
    p, g = pred[valid].astype(np.float64), gt[valid].astype(np.float64)
    median_gt = float(np.median(g))
    return DepthCheck(
        j,
        scale,
        float(np.mean(np.abs(scale * p - g) / g)),
        float(np.mean(np.abs(depth_scale * p - g) / g)),
        float(np.mean(np.abs(median_gt - g) / g)),
    )


def fly(
    arena: Arena,
    setup: FlightSetup,
    network: NetworkDepth | None,
    *,
    mode: str,
    seed: int,
    keep_data: bool,
    times: PhaseTimes | None = None,
    after_learning: Callable[[], None] | None = None,
    constant_depth: bool = False,
) -> FlightRecord:
    """Fly one flight in ``arena`` (module docstring); ``network`` None steers by GT depth, or with
    ``constant_depth`` by one constant depth (the mode ``straight``).

    Args:
        mode: the flight mode's name (recorded).
        seed: seed of the event camera's thresholds and noise (the arena has its own).
        keep_data: keep events, GT depth and poses for writing the flight's sequence file.
        times: phase times to add to (a fresh :class:`PhaseTimes` if None; read it back from the caller's).
        after_learning: called after every learning step of ``network`` with its weights after the step,
            in step order (e.g. to save and score a checkpoint; its time is no phase's). An asynchronous
            learner's steps are waited for within the flight, its last one at the flight's end.
    """
    times = times if times is not None else PhaseTimes()
    drone, height = setup.drone, arena.height
    h, w = arena.renderer.height, arena.renderer.width
    state = DroneState(arena.start_xy.copy(), arena.start_heading, 0.0)
    pose = camera_pose(state, height, drone.pitch_deg)
    if constant_depth and network is not None:
        raise ValueError("constant_depth flies without a network")
    # Steering by GT or a constant without recording, nothing reads the events: the camera is not run.
    camera = None
    if network is not None or keep_data:
        camera = EventCamera(arena.renderer, setup.sim, np.random.default_rng(seed), 0.0, pose)
    depth_grid = RayGrid.for_image(arena.K, h, w, 1)
    pilot = SafetyPilot(arena, setup.pilot, drone.speed)
    n = setup.n_bins
    t_edges = np.arange(n + 1) * setup.bin_duration
    xy, heading = np.zeros((n + 1, 2)), np.zeros(n + 1)
    xy[0], heading[0] = state.xy, state.heading
    piloted, commands = np.zeros(n, dtype=bool), np.zeros(n)
    depths = [arena.renderer.depth(pose, depth_grid)] if keep_data else []
    poses = [pose] if keep_data else []
    events_kept = []
    segments: list[Segment] = []
    checks: list[DepthCheck] = []
    segment_start, segment_distance = float(t_edges[min(setup.warmup_bins, n)]), 0.0
    world_command, speed, in_contact, collisions = 0.0, None, False, 0
    min_clearance = float(arena.clearance(state.xy)[0])
    scoring = [0.0]  # wall seconds of after_learning within the current learning phase (no phase's time)
    steers_by_gt = network is None and not constant_depth
    constant = np.ones((h, w), dtype=np.float32)  # the depth of constant_depth: every controller bin alike

    def after_step() -> None:
        if after_learning is not None:
            began = time.perf_counter()
            after_learning()
            scoring[0] += time.perf_counter() - began

    for j in range(n):
        step = Step(state, float(t_edges[j]), world_command, drone, height, speed)
        flown_by_pilot = pilot.active
        if camera is not None:
            started = time.perf_counter()
            renders_before = camera.render_seconds
            events = camera.advance(step.pose, float(t_edges[j + 1]))
            rendering = camera.render_seconds - renders_before
            times.render += rendering
            times.esim += time.perf_counter() - started - rendering
        state = step.state(float(t_edges[j + 1]))
        pose = camera_pose(state, height, drone.pitch_deg)
        xy[j + 1], heading[j + 1] = state.xy, state.heading
        piloted[j] = flown_by_pilot
        if not flown_by_pilot and j >= setup.warmup_bins:
            segment_distance += drone.speed * setup.bin_duration

        checked = network is not None and (j + 1) % setup.check_every == 0
        gt_depth = None
        if steers_by_gt or keep_data or checked:
            started = time.perf_counter()
            gt_depth = arena.renderer.depth(pose, depth_grid)
            times.gt_depth += time.perf_counter() - started
        if constant_depth:
            depth = constant
        elif network is None:
            depth = gt_depth
        else:
            started = time.perf_counter()
            frame = np.zeros((2, h, w), dtype=np.float32)
            if not is_empty_bin(events.t, setup.min_events):
                frame = count_frame(events.x, events.y, events.p, h, w, source=f"flight {seed} bin {j}")
            predicted = network.depth(frame)
            network.observe(events)
            depth = predicted * np.float32(setup.depth_scale)
            times.network += time.perf_counter() - started
            if checked:
                started = time.perf_counter()
                check = check_depth(j, predicted, gt_depth, setup.depth_scale)
                if check is not None:
                    checks.append(check)
                times.gt_depth += time.perf_counter() - started
            if network.window_due():
                started, scoring[0] = time.perf_counter(), 0.0
                network.learn(f"in flight {mode}/{seed} at bin {j}", after_step)
                times.learning += time.perf_counter() - started - scoring[0]

        started = time.perf_counter()
        commands[j] = yaw_rate_command(depth, setup.controller)
        times.controller += time.perf_counter() - started

        started = time.perf_counter()
        clearance = float(arena.clearance(state.xy)[0])
        min_clearance = min(min_clearance, clearance)
        touching = clearance < drone.radius
        collisions += int(touching and not in_contact)
        in_contact = touching
        # The command decided now is flown in bin j + 1: straight while that bin is still a warm-up bin.
        flown_command = 0.0 if j + 1 < setup.warmup_bins else -commands[j]
        decision = pilot.decide(state, flown_command)
        if decision.took_over:
            segments.append(
                Segment(
                    segment_distance,
                    segment_start,
                    float(t_edges[j + 1]),
                    ENDED_BY_INTERVENTION,
                    (float(state.xy[0]), float(state.xy[1])),
                    decision.cause,
                )
            )
        if decision.handed_back:
            segment_start, segment_distance = float(t_edges[j + 1]), 0.0
        world_command = flown_command if decision.command is None else decision.command
        speed = decision.speed
        times.pilot += time.perf_counter() - started
        if keep_data:
            events_kept.append(events)
            depths.append(gt_depth)
            poses.append(pose)
    if network is not None:  # an asynchronous learner's last step (a partly filled window is dropped)
        started, scoring[0] = time.perf_counter(), 0.0
        network.finish(after_step)
        times.learning += time.perf_counter() - started - scoring[0]
    if not pilot.active:
        end_xy = (float(state.xy[0]), float(state.xy[1]))
        segments.append(Segment(segment_distance, segment_start, float(t_edges[-1]), ENDED_BY_END, end_xy))
    return FlightRecord(
        mode=mode,
        seed=seed,
        t_edges=t_edges,
        xy=xy,
        heading=heading,
        piloted=piloted,
        command=commands,
        segments=segments,
        collisions=collisions,
        min_clearance=min_clearance,
        learning_steps=0 if network is None else network.stats.steps,
        depth_checks=checks,
        events=events_kept,
        depth=np.array(depths, dtype=np.float32) if keep_data else None,
        cam_pose=np.array(poses) if keep_data else None,
    )
