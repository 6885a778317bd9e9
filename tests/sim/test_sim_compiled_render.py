"""The compiled renderer (``SimConfig.renderer = "compiled"``, sim/render_cpu.cpp) against the numpy renderer.

Tolerances, from the C++ source's float32 arithmetic (the same operations in the same order as numpy, no
contraction): ray casting is bit-identical (depth, surface ids and rays; the bounds below leave room for a
compiler that rounds one edge ray differently), and the log intensity differs only where numpy's SIMD exp,
log and log2 and the source's polynomials round differently: measured at most 4.2e-7 (about one float32
ulp at |log I| in [2, 4)) over every world and pose here, bounded at 2e-6 (four ulps at the largest
|log I|, log(log_eps) = -6.9), far below an event threshold (0.2).
"""

import dataclasses

import numpy as np
import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from evdepth.compiled import ToolchainMissing
from evdepth.errors import EvdepthInputError
from evdepth.fly.event_camera import EventCamera
from evdepth.sim import compiled_render
from evdepth.sim.config import SimConfig
from evdepth.sim.esim import simulate_events
from evdepth.sim.render import Frame, Renderer
from evdepth.sim.rigid import camera_rotation, make_pose
from evdepth.sim.world import build_world

H, W = 48, 64
DURATION = 2.0
MAX_SURFACE_MISMATCH = 1e-3  # fraction of samples whose surface ids may differ (exact edges)
DEPTH_RTOL = 1e-5
LOG_ATOL = 2e-6


@pytest.fixture(scope="module", autouse=True)
def compiled_renderer_available():
    """Skip (with the reason) where no C++ toolchain exists; a failed build is a failure."""
    try:
        compiled_render.extension()
    except ToolchainMissing as exc:
        pytest.skip(f"the compiled renderer cannot be built here: {exc}")


def sim_config(dataset: str, **overrides) -> SimConfig:
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        values = OmegaConf.to_container(compose(config_name=f"dataset/{dataset}").dataset.sim)
    return SimConfig.from_mapping({**values, **overrides})


# Every layout, four texture families; the street has the untextured sky and poles ending below it.
WORLDS = {
    "room_noise": ("synthetic", {}),
    "room_stripes": ("synthetic", {"scene": "room_stripes"}),
    "forest_blobs": ("synthetic_drone_blobs", {}),
    "flight_noise": ("synthetic_flight", {}),
    "flight_checker": ("synthetic_flight", {"scene": "flight_checker"}),
    "street_blobs": ("synthetic_street_blobs", {}),
    "street_checker": ("synthetic_street", {"scene": "street_checker"}),
}


def renderers(name: str, supersample: int):
    dataset, overrides = WORLDS[name]
    cfg = sim_config(dataset, supersample=supersample, **overrides)
    numpy_renderer, trajectory, K, _ = build_world(cfg, height=H, width=W, duration=DURATION, seed=1)
    compiled = Renderer(
        numpy_renderer.scene, numpy_renderer.texture, K, H, W, dataclasses.replace(cfg, renderer="compiled")
    )
    return numpy_renderer, compiled, trajectory


def close_poses(scene, height: float) -> list[np.ndarray]:
    """Poses beside obstacles: 0.1 m off a box face looking along it (the box crosses the camera plane),
    0.05 m off the shortest pole looking past it, and 1 m off it looking at it and up (its top in view where
    it ends below the ceiling)."""
    poses = []
    if scene.n_boxes:
        centre, half, yaw = scene.box_centre[0], scene.box_half[0], float(scene.box_yaw[0])
        outward = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        position = centre + (half[0] + 0.1) * outward
        position[:2] = np.clip(position[:2], 0.2, scene.room[:2] - 0.2)  # inside the room
        position[2] = min(height, 2 * half[2] - 0.1)
        for turn in (-0.3, 0.3):
            poses.append(make_pose(camera_rotation(yaw + np.pi / 2 + turn, 0.0, 0.0), position))
    if scene.n_poles:
        p = int(np.argmin(scene.pole_tops))
        xy, radius = scene.pole_centre[p], float(scene.pole_radius[p])
        beside = np.array([xy[0] + radius + 0.05, xy[1], height])
        poses.append(make_pose(camera_rotation(np.pi / 2 + 0.6, 0.0, 0.0), beside))
        side = 1.0 if xy[1] <= scene.room[1] / 2 else -1.0  # towards the room's (street's) middle
        facing = np.array([xy[0], xy[1] + side * (radius + 1.0), height])
        poses.append(make_pose(camera_rotation(-side * np.pi / 2, -0.6, 0.0), facing))
    return poses


def assert_frames_agree(reference: Frame, frame: Frame) -> None:
    assert frame.log_intensity.shape == reference.log_intensity.shape
    assert frame.log_intensity.dtype == np.float64 and frame.hit.depth.dtype == np.float32
    assert frame.hit.surface.dtype == np.int64
    same = frame.hit.surface == reference.hit.surface
    assert 1 - same.mean() <= MAX_SURFACE_MISMATCH
    np.testing.assert_allclose(frame.hit.depth[same], reference.hit.depth[same], rtol=DEPTH_RTOL)
    for ray in ("dx", "dy", "dz"):
        np.testing.assert_array_equal(getattr(frame.hit, ray), getattr(reference.hit, ray))
    np.testing.assert_allclose(frame.log_intensity, reference.log_intensity, rtol=0, atol=LOG_ATOL)


@pytest.mark.parametrize("name", sorted(WORLDS))
def test_compiled_frames_match_numpy_on_every_layout(name):
    numpy_renderer, compiled, trajectory = renderers(name, supersample=1)
    poses = [trajectory.pose(t) for t in np.linspace(0.0, DURATION, 5)]
    height = float(trajectory.pose(0.0)[2, 3])
    poses += close_poses(numpy_renderer.scene, height)
    with np.errstate(divide="ignore", invalid="ignore"):
        for pose in poses:
            assert_frames_agree(numpy_renderer.render(pose), compiled.render(pose))


@pytest.mark.parametrize("name", ["room_noise", "street_checker"])
def test_compiled_supersampled_frames_match_numpy(name):
    numpy_renderer, compiled, trajectory = renderers(name, supersample=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        for t in np.linspace(0.0, DURATION, 3):
            reference, frame = numpy_renderer.render(trajectory.pose(t)), compiled.render(trajectory.pose(t))
            assert reference.hit.depth.shape == frame.hit.depth.shape == (2 * H, 2 * W)
            assert_frames_agree(reference, frame)


def test_the_street_cases_see_the_sky_and_a_pole_ending_below_it():
    numpy_renderer, compiled, trajectory = renderers("street_checker", supersample=1)
    scene = numpy_renderer.scene
    assert scene.pole_top is not None and np.all(scene.pole_tops < scene.room[2])
    looking_up = close_poses(scene, float(trajectory.pose(0.0)[2, 3]))[-1]
    centre_column = compiled.render(looking_up).hit.surface[:, W // 2]
    shortest = scene.first_pole_id + int(np.argmin(scene.pole_tops))
    assert centre_column[-1] == shortest and centre_column[0] != shortest  # the pole, then over its top
    assert (compiled.render(trajectory.pose(0.0)).hit.surface == 5).any()  # the untextured sky
    assert scene.surface_table[5, 12] == 0


def test_events_of_the_compiled_renderer_match_numpy():
    """ESIM end to end (the dataset's simulate_events and the flight's bin-by-bin EventCamera)."""
    numpy_renderer, compiled, trajectory = renderers("flight_noise", supersample=1)
    cfg = sim_config("synthetic_flight")
    duration = 0.3
    counts, renders = {}, {}
    for name, renderer in (("numpy", numpy_renderer), ("compiled", compiled)):
        events, stats = simulate_events(renderer, trajectory, cfg, duration, np.random.default_rng(3))
        counts[name], renders[name] = len(events), stats.n_renders
        camera = EventCamera(renderer, cfg, np.random.default_rng(3), 0.0, trajectory.pose(0.0))
        binned = [len(camera.advance(trajectory.pose, t1)) for t1 in np.arange(1, 16) * 0.02]
        assert sum(binned) == pytest.approx(len(events), rel=0.02)
    assert counts["numpy"] > 1000
    assert counts["compiled"] == pytest.approx(counts["numpy"], rel=0.01)
    assert renders["compiled"] == pytest.approx(renders["numpy"], rel=0.05)


def test_renderer_field_is_validated():
    with pytest.raises(EvdepthInputError, match="'renderer'"):
        SimConfig(renderer="opengl")


def test_missing_compiler_names_the_field_and_the_fix(monkeypatch):
    monkeypatch.setenv("CXX", "no-such-compiler-xyz")
    with pytest.raises(ToolchainMissing, match="'renderer' = 'compiled'.*no-such-compiler-xyz.*'numpy'"):
        compiled_render.extension.__wrapped__()
