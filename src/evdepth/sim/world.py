"""The built-in synthetic event world: one call from a configuration and a seed to a full Sequence."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

import evdepth
from evdepth.checks import check_int, check_positive
from evdepth.events.binning import bin_events
from evdepth.events.sequence import Sequence, gt_values
from evdepth.sim.camera import pinhole_intrinsics
from evdepth.sim.config import SimConfig
from evdepth.sim.esim import simulate_events
from evdepth.sim.groundtruth import ground_truth
from evdepth.sim.render import Renderer
from evdepth.sim.scene import build_scene
from evdepth.sim.textures import MipTexture, make_texture
from evdepth.sim.trajectory import make_trajectory

# Camera path samples per second used to keep obstacles clear of the trajectory.
_PATH_SAMPLES_PER_S = 200


def build_world(cfg: SimConfig, *, height: int, width: int, duration: float, seed: int):
    """The random parts of one sequence: (renderer, trajectory, K, rng for the event generator).

    Draw order is fixed (trajectory, scene, texture, then events), so a seed always gives the same world.
    """
    rng = np.random.default_rng(seed)
    K = pinhole_intrinsics(height, width, cfg.fov_deg)
    trajectory = make_trajectory(cfg, rng, duration)
    times = np.linspace(0.0, duration, max(2, int(np.ceil(duration * _PATH_SAMPLES_PER_S)) + 1))
    scene = build_scene(cfg, trajectory.positions(times), rng)
    texture = MipTexture(make_texture(cfg.texture_family, cfg, rng))
    return Renderer(scene, texture, K, height, width, cfg), trajectory, K, rng


def simulate_sequence(
    cfg: SimConfig,
    *,
    height: int,
    width: int,
    duration: float,
    bin_duration: float,
    bin_cap: int | None,
    seed: int,
) -> Sequence:
    """Simulate events over [0, duration) and the exact ground truth at the resulting bin edges.

    Args:
        cfg: simulator configuration.
        height, width: sensor size [px].
        duration: simulated span [s].
        bin_duration: nominal bin length [s]; bins are cut with :func:`~evdepth.events.binning.bin_events`.
        bin_cap: optional maximum number of events per bin (ends bins early; GT follows the actual edges).
        seed: seed of the numpy Generator that draws everything random.
    """
    source = "simulate_sequence"
    height, width = check_int(source, "height", height, low=2), check_int(source, "width", width, low=2)
    check_positive(source, "duration", duration)
    seed = check_int(source, "seed", seed, low=0)
    check_positive(source, "bin_duration", bin_duration)
    check_int(source, "bin_cap", bin_cap, low=1, allow_none=True)
    renderer, trajectory, K, rng = build_world(cfg, height=height, width=width, duration=duration, seed=seed)
    events, stats = simulate_events(renderer, trajectory, cfg, duration, rng)
    bins = bin_events(events.t, bin_duration, bin_cap, t_start=0.0, t_end=duration, source=source)
    gt = ground_truth(renderer, trajectory, K, bins.t_edges)
    scene = renderer.scene
    return Sequence(
        events=events,
        bins=bins,
        K=K,
        height=height,
        width=width,
        **gt_values(gt),
        attrs={
            "source": "synthetic",
            "sim_config": asdict(cfg),
            "seed": int(seed),
            "evdepth_version": evdepth.__version__,
            "sim_stats": stats.as_dict(),
            "n_boxes": scene.n_boxes,
            "n_poles": scene.n_poles,
            "n_obstacles_not_placed": scene.n_placement_failures,
        },
    )
