"""The flight-arena and street worlds: forward paths, obstacle placement, GT consistency, bad input."""

import dataclasses
import math

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from evdepth.errors import EvdepthInputError
from evdepth.geometry import flow_from_depth_pose
from evdepth.sim.camera import RayGrid, pinhole_intrinsics
from evdepth.sim.config import FORWARD_LAYOUTS, SCENE_FAMILIES, SimConfig
from evdepth.sim.placement import distance
from evdepth.sim.rigid import camera_rotation, make_pose
from evdepth.sim.scene import _cast_box, _cast_pole, build_scene, cast_rays
from evdepth.sim.world import build_world, simulate_sequence

H, W = 32, 40
DURATION = 2.0
NEW_DATASETS = {
    "synthetic_flight": ("flight_noise", "flight"),
    "synthetic_flight_blobs": ("flight_blobs", "flight"),
    "synthetic_street": ("street_noise", "street"),
    "synthetic_street_blobs": ("street_blobs", "street"),
}


def dataset(name: str):
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        return compose(config_name=f"dataset/{name}").dataset


def sim_config(name: str, **overrides) -> SimConfig:
    values = OmegaConf.to_container(dataset(name).sim)
    values.update(overrides)
    return SimConfig.from_mapping(values)


FLIGHT, STREET = sim_config("synthetic_flight"), sim_config("synthetic_street")


@pytest.mark.parametrize("name", sorted(NEW_DATASETS))
def test_new_dataset_configs_compose_with_the_base_settings(name):
    composed = dataset(name)
    scene, layout = NEW_DATASETS[name]
    assert (composed.height, composed.width, composed.bin_duration, composed.sequence_duration) == (
        128,
        160,
        0.02,
        2.0,
    )
    cfg = SimConfig.from_mapping(OmegaConf.to_container(composed.sim))
    assert cfg.scene == scene and cfg.layout == layout and cfg.motion == "forward"
    assert composed.name == f"synthetic_{scene}"


def path_samples(trajectory, duration=DURATION, rate=1000):
    times = np.linspace(0.0, duration, int(duration * rate) + 1)
    return times, trajectory.positions(times)


@pytest.mark.parametrize(
    ("cfg", "seed"),
    [(FLIGHT, 0), (FLIGHT, 1), (FLIGHT, 2), (STREET, 0), (STREET, 1)],
    ids=["flight0", "flight1", "flight2", "street0", "street1"],
)
def test_obstacles_keep_their_clearance_from_the_whole_path(cfg, seed):
    renderer, trajectory, _, _ = build_world(cfg, height=H, width=W, duration=DURATION, seed=seed)
    scene = renderer.scene
    _, path = path_samples(trajectory)
    obstacles = scene.obstacles()
    assert scene.n_placement_failures == 0 and len(obstacles) >= 20
    gaps = np.array([distance(path, obstacle) for obstacle in obstacles])
    assert gaps.min() >= cfg.obstacle_clearance
    room = scene.room
    assert np.all(path[:, :2] >= cfg.wall_margin) and np.all(path[:, :2] <= room[:2] - cfg.wall_margin)
    if cfg.layout == "flight":
        assert scene.n_boxes == cfg.n_boxes + cfg.flight_panels and scene.n_poles == cfg.n_poles
        assert gaps.max() <= cfg.obstacle_distance_max
    else:
        assert scene.n_poles == cfg.street_poles and np.all(scene.pole_top < cfg.room_height)
        # Buildings on both sides of the street, parked cars in between.
        sides = np.sign(scene.box_centre[:, 1] - room[1] / 2)
        cars = np.sum(scene.box_half[:, 2] == cfg.car_height / 2)
        assert {-1.0, 1.0} <= set(sides) and cars == cfg.street_cars


@pytest.mark.parametrize("cfg", [FLIGHT, STREET], ids=["flight", "street"])
def test_forward_path_flies_ahead_level_within_its_bounds(cfg):
    for seed in range(3):
        _, trajectory, _, _ = build_world(cfg, height=H, width=W, duration=DURATION, seed=seed)
        times, path = path_samples(trajectory)
        np.testing.assert_allclose(path[:, 2], cfg.forward_height)
        step = np.diff(path, axis=0)
        speed = np.linalg.norm(step, axis=1) / np.diff(times)
        assert cfg.forward_speed_min <= speed.min() and speed.max() <= 1.05 * cfg.forward_speed_max
        poses = np.array([trajectory.pose(t) for t in times])
        forward = poses[:-1, :3, 2]  # camera z axis in the world
        heading = step / np.linalg.norm(step, axis=1, keepdims=True)
        assert np.median(np.sum(forward * heading, axis=1)) > 0.99  # it looks where it goes
        yaw = np.unwrap(np.arctan2(forward[:, 1], forward[:, 0]))
        yaw_rate = np.abs(np.diff(yaw) / np.diff(times[:-1]))
        assert yaw_rate.max() <= cfg.forward_yaw_rate_max + 0.05
        # Sideways excursion from the straight line through the start along the initial heading.
        along = path[:, :2] - trajectory.start[:2]
        normal = np.array([-math.sin(trajectory.yaw0), math.cos(trajectory.yaw0)])
        assert np.abs(along @ normal).max() <= cfg.forward_lateral_max + 1e-9
        if cfg.layout == "street":
            assert trajectory.yaw0 == 0.0 and np.all(np.diff(path[:, 0]) > 0)  # along the street


def test_same_seed_gives_the_same_world_and_another_seed_another():
    a, ta, _, _ = build_world(STREET, height=H, width=W, duration=DURATION, seed=4)
    b, tb, _, _ = build_world(STREET, height=H, width=W, duration=DURATION, seed=4)
    c, tc, _, _ = build_world(STREET, height=H, width=W, duration=DURATION, seed=5)
    np.testing.assert_array_equal(a.scene.box_centre, b.scene.box_centre)
    np.testing.assert_array_equal(ta.pose(1.3), tb.pose(1.3))
    assert a.scene.box_centre.shape != c.scene.box_centre.shape or not np.array_equal(
        a.scene.box_centre, c.scene.box_centre
    )
    assert tc.speed != ta.speed


FORWARD_FAMILIES = sorted(s for s, (_, layout) in SCENE_FAMILIES.items() if layout in FORWARD_LAYOUTS)


@pytest.mark.parametrize("scene", FORWARD_FAMILIES)
def test_every_forward_scene_family_simulates(scene):
    base = FLIGHT if SCENE_FAMILIES[scene][1] == "flight" else STREET
    cfg = SimConfig(**{**vars(base), "scene": scene})
    seq = simulate_sequence(cfg, height=24, width=32, duration=0.02, bin_duration=0.01, bin_cap=None, seed=1)
    assert seq.n_bins == 2 and np.all(seq.depth > 0) and len(seq.events) > 0
    seq.events.validate(24, 32)


@pytest.fixture(scope="module", params=["synthetic_flight", "synthetic_street"])
def sequence(request):
    cfg = sim_config(request.param)
    return simulate_sequence(cfg, height=H, width=W, duration=0.1, bin_duration=0.02, bin_cap=None, seed=3)


def test_gt_flow_is_the_flow_of_gt_depth_and_pose(sequence):
    """``flow_bwd`` is docs/design.md §5's depth-pose flow negated (float error only); ``flow`` agrees with it
    to first order in the motion (they live on the grids of the two bin edges)."""
    depth = torch.from_numpy(sequence.depth).double()[:, None]
    pose = torch.from_numpy(sequence.rel_pose).double()
    flow = flow_from_depth_pose(depth[1:], pose, sequence.K)
    assert torch.all(depth > 0)  # closed worlds: every ray hits something (the street's sky included)
    backward = torch.from_numpy(sequence.flow_bwd).double()
    torch.testing.assert_close(-flow, backward, atol=1e-4, rtol=0)
    forward = torch.from_numpy(sequence.flow).double()
    error = (flow - forward).norm(dim=1)
    magnitude = forward.norm(dim=1)
    assert magnitude.median() > 0.1 and len(sequence.events) > 100
    assert error.median() < 0.05 * magnitude.median()


def test_the_street_sky_is_untextured():
    renderer, trajectory, _, _ = build_world(STREET, height=64, width=80, duration=DURATION, seed=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        frame = renderer.render(trajectory.pose(0.5))
    sky = frame.hit.surface == 5
    assert sky.mean() > 0.05
    assert np.ptp(frame.log_intensity[sky]) < 1e-5 < np.ptp(frame.log_intensity[~sky])


@pytest.mark.parametrize(
    ("cfg", "overrides", "field"),
    [
        (FLIGHT, {"motion": "drone"}, "motion"),
        (STREET, {"motion": "random6dof"}, "motion"),
        (STREET, {"lane_offset": -4.0}, "lane_offset"),  # the lane runs into the parked cars
        (STREET, {"forward_lateral_max": 3.0}, "lane_offset"),
        (STREET, {"room_width": 20.0}, "room_width"),  # no room for the buildings
        (STREET, {"street_pole_height_min": 1.0}, "street_pole_height_min"),  # the camera sees pole tops
        (STREET, {"building_height_max": 40.0}, "building_height_max"),  # above the sky
        (STREET, {"sidewalk_width": 10.0}, "sidewalk_width"),
        (FLIGHT, {"forward_height": 3.8}, "forward_height"),
        (FLIGHT, {"obstacle_distance_max": 0.4}, "obstacle_distance_max"),
        (FLIGHT, {"forward_speed_min": 0.0}, "forward_speed_min"),
        (FLIGHT, {"forward_speed_max": 0.2}, "forward_speed_max"),
        (FLIGHT, {"max_unplaced_fraction": 1.0}, "max_unplaced_fraction"),
    ],
)
def test_bad_world_configs_name_the_field(cfg, overrides, field):
    values = {**vars(cfg), **overrides}
    with pytest.raises(EvdepthInputError, match=f"'{field}'"):
        SimConfig(**values)


@pytest.mark.parametrize(
    ("cfg", "overrides", "field"),
    [
        # The path cannot keep wall_margin: an arena smaller than the flight, a street shorter than the drive.
        (
            FLIGHT,
            {"room_length": 3.0, "room_width": 3.0, "forward_speed_min": 2.5, "placement_attempts": 20},
            "room_length",
        ),
        (STREET, {"room_length": 25.0}, "room_length"),
        # Too many obstacles for the space: more than max_unplaced_fraction of them cannot be placed.
        (FLIGHT, {"box_size_min": 3.0, "box_size_max": 4.0, "placement_attempts": 5}, "n_boxes"),
        (
            FLIGHT,
            {"n_poles": 200, "pole_radius_min": 0.6, "pole_radius_max": 0.8, "placement_attempts": 5},
            "n_poles",
        ),
        (STREET, {"street_cars": 80, "placement_attempts": 20}, "street_cars"),
    ],
)
def test_worlds_that_cannot_be_built_name_the_field(cfg, overrides, field):
    bad = SimConfig(**{**vars(cfg), **overrides})
    with pytest.raises(EvdepthInputError, match=f"'{field}'"):
        build_world(bad, height=H, width=W, duration=DURATION, seed=0)


def test_a_pole_top_below_the_view_lets_the_rays_above_it_pass():
    cfg = SimConfig(n_boxes=0, n_poles=0)
    empty = build_scene(cfg, np.array([[4.0, 3.0, 1.5]]), np.random.default_rng(0))
    pole_xy, radius, top = np.array([6.0, 3.2]), 0.3, 1.8
    scene = dataclasses.replace(
        empty,
        pole_centre=pole_xy[None],
        pole_radius=np.array([radius]),
        pole_top=np.array([top]),
        pole_map=np.array([[0.0, 10.0, 0.0, 0.0]]),
        surface_table=np.concatenate([empty.surface_table, empty.surface_table[:1]]),
    )
    K = pinhole_intrinsics(H, W, cfg.fov_deg)
    origin = np.array([4.0, 3.0, 1.2])
    pose = make_pose(camera_rotation(0.0, 0.0, 0.0), origin)
    hit = cast_rays(scene, pose[:3, :3], pose[:3, 3], RayGrid.for_image(K, H, W))
    # Float64 reference: the cylinder's entry point counts only at or below the top (and before the floor).
    cols, rows = np.meshgrid(np.arange(W), np.arange(H))
    d_cam = np.stack([(cols - K[0, 2]) / K[0, 0], (rows - K[1, 2]) / K[1, 1], np.ones((H, W))], -1)
    d = d_cam @ pose[:3, :3].T
    o = origin[:2] - pole_xy
    a = d[..., 0] ** 2 + d[..., 1] ** 2
    b = o @ np.moveaxis(d[..., :2], -1, 0).reshape(2, -1)
    disc = b.reshape(H, W) ** 2 - a * (o @ o - radius**2)
    t = (-b.reshape(H, W) - np.sqrt(np.maximum(disc, 0))) / a
    with np.errstate(divide="ignore"):
        floor = np.where(d[..., 2] < 0, -origin[2] / d[..., 2], np.inf)  # the room's other faces are farther
    in_front = (disc >= 0) & (t > 0) & (t < floor)
    on_pole = in_front & (origin[2] + t * d[..., 2] <= top)
    over_top = in_front & ~on_pole
    assert on_pole.sum() > 20 and over_top.sum() > 20  # both the pole and the view over its top
    np.testing.assert_array_equal(hit.surface == scene.first_pole_id, on_pole)
    np.testing.assert_allclose(hit.depth[on_pole], t[on_pole], rtol=1e-5)


@pytest.mark.parametrize("cfg", [FLIGHT, STREET], ids=["flight", "street"])
def test_rectangles_clipped_at_the_camera_plane_change_no_hit(cfg):
    """cast_rays against a brute-force cast of every obstacle over the whole image, in scene order."""
    renderer, trajectory, K, _ = build_world(cfg, height=H, width=W, duration=DURATION, seed=1)
    scene, grid = renderer.scene, RayGrid.for_image(K, H, W)
    full = (0, H, 0, W)
    for t in np.linspace(0.0, DURATION, 9):
        pose = trajectory.pose(t)
        hit = cast_rays(scene, pose[:3, :3], pose[:3, 3], grid)
        room_only = dataclasses.replace(
            scene,
            box_centre=scene.box_centre[:0],
            box_half=scene.box_half[:0],
            box_yaw=scene.box_yaw[:0],
            pole_centre=scene.pole_centre[:0],
            pole_radius=scene.pole_radius[:0],
            pole_map=scene.pole_map[:0],
            pole_top=None,
        )
        reference = cast_rays(room_only, pose[:3, :3], pose[:3, 3], grid)
        depth, surface = reference.depth, reference.surface + 0
        o = pose[:3, 3].astype(np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            for b in range(scene.n_boxes):
                _cast_box(scene, b, o, hit.dx, hit.dy, hit.dz, depth, surface, full)
            for p in range(scene.n_poles):
                _cast_pole(scene, p, o, hit.dx, hit.dy, hit.dz, depth, surface, full)
        np.testing.assert_array_equal(hit.depth, depth)
        np.testing.assert_array_equal(hit.surface, surface)
