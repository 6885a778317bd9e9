"""simulate_sequence end to end: determinism, ground truth at the actual bin edges, pose conventions."""

import json

import numpy as np
import pytest
import torch

from evdepth.errors import EvdepthInputError
from evdepth.geometry.rotation import axis_angle_to_matrix
from evdepth.sim.config import FORWARD_LAYOUTS, SCENE_FAMILIES, SimConfig
from evdepth.sim.rigid import invert_pose
from evdepth.sim.scene import _distance_to_box
from evdepth.sim.world import build_world, simulate_sequence

H, W = 32, 40
KW = dict(height=H, width=W, duration=0.08, bin_duration=0.02)


@pytest.fixture(scope="module")
def sequence():
    return simulate_sequence(SimConfig(), bin_cap=None, seed=7, **KW)


def test_sequence_fields_have_the_documented_shapes_and_types(sequence):
    n = sequence.n_bins
    assert n == 4 and sequence.bins.t_edges[0] == 0.0 and sequence.bins.t_edges[-1] == pytest.approx(0.08)
    assert sequence.depth.shape == (n + 1, H, W) and sequence.depth.dtype == np.float32
    assert sequence.cam_pose.shape == (n + 1, 4, 4) and sequence.cam_pose.dtype == np.float64
    assert sequence.rel_pose.shape == (n, 6) and sequence.rel_pose.dtype == np.float32
    assert sequence.flow.shape == (n, 2, H, W) and sequence.flow_bwd.shape == (n, 2, H, W)
    assert np.all(sequence.depth > 0)  # a closed room: every ray hits something
    ev = sequence.events
    ev.validate(H, W)
    assert len(ev) > 100 and set(np.unique(ev.p)) == {-1, 1}
    np.testing.assert_array_equal(ev.x, np.round(ev.x))  # pixel centres
    assert sequence.bins.offsets[-1] == len(ev)


def test_attrs_carry_json_serialisable_provenance(sequence):
    attrs = json.loads(json.dumps(sequence.attrs))
    assert attrs["source"] == "synthetic" and attrs["seed"] == 7
    assert SimConfig.from_mapping(attrs["sim_config"]) == SimConfig()
    assert "evdepth_version" in attrs


def test_same_seed_gives_identical_sequences_and_another_seed_does_not(sequence):
    again = simulate_sequence(SimConfig(), bin_cap=None, seed=7, **KW)
    for name in ("t", "x", "y", "p"):
        np.testing.assert_array_equal(getattr(again.events, name), getattr(sequence.events, name))
    for name in ("depth", "cam_pose", "rel_pose", "flow", "flow_bwd"):
        np.testing.assert_array_equal(getattr(again, name), getattr(sequence, name))
    other = simulate_sequence(SimConfig(), bin_cap=None, seed=8, **KW)
    assert len(other.events) != len(sequence.events) or not np.array_equal(other.events.t, sequence.events.t)


def test_relative_pose_maps_points_from_the_later_camera_into_the_earlier(sequence):
    rng = np.random.default_rng(0)
    points = rng.uniform(-2, 2, (50, 3)) + [0, 0, 3]  # in the camera frame at edge j + 1
    rotation = axis_angle_to_matrix(torch.from_numpy(sequence.rel_pose[:, :3]).double()).numpy()
    for j in range(sequence.n_bins):
        world = points @ sequence.cam_pose[j + 1][:3, :3].T + sequence.cam_pose[j + 1][:3, 3]
        expected = (world - sequence.cam_pose[j][:3, 3]) @ sequence.cam_pose[j][:3, :3]
        mapped = points @ rotation[j].T + sequence.rel_pose[j, 3:]
        np.testing.assert_allclose(mapped, expected, atol=1e-5)
    assert np.abs(sequence.rel_pose).max() > 1e-3  # the camera moves


def test_forward_and_backward_flow_are_consistent(sequence):
    """Following the forward flow and then the backward flow at the landing point returns home."""
    j = 1
    fwd, bwd = sequence.flow[j], sequence.flow_bwd[j]
    rows, cols = np.mgrid[0:H, 0:W]
    tx, ty = cols + fwd[0], rows + fwd[1]
    ix, iy = np.rint(tx).astype(int), np.rint(ty).astype(int)
    inside = (ix >= 1) & (ix < W - 1) & (iy >= 1) & (iy < H - 1)
    # Nearest-neighbour lookup of the backward flow: error up to |grad flow| * 0.5 px.
    back = np.zeros_like(fwd)
    back[:, inside] = bwd[:, iy[inside], ix[inside]]
    residual = np.hypot(*(fwd + back))[inside]
    assert np.hypot(*fwd).mean() > 0.3
    assert np.median(residual) < 0.05


def test_ground_truth_is_at_the_actual_edges_of_capped_bins(sequence):
    cap = int(sequence.bins.counts().max()) // 2
    seq = simulate_sequence(SimConfig(), bin_cap=cap, seed=7, **KW)
    edges = seq.bins.t_edges
    assert seq.bins.counts().max() <= cap
    assert np.any(np.abs(np.diff(edges) - 0.02) > 1e-9)  # the cap made bins non-uniform
    _, trajectory, _, _ = build_world(SimConfig(), height=H, width=W, duration=0.08, seed=7)
    for j, t in enumerate(edges):
        np.testing.assert_array_equal(seq.cam_pose[j], trajectory.pose(float(t)))
    assert seq.depth.shape[0] == len(edges) and seq.flow.shape[0] == len(edges) - 1


@pytest.mark.parametrize("motion", ["random6dof", "drone"])
def test_trajectories_stay_in_the_free_space(motion):
    cfg = SimConfig(motion=motion, scene="forest_noise" if motion == "drone" else "room_noise")
    renderer, trajectory, _, _ = build_world(cfg, height=H, width=W, duration=2.0, seed=3)
    scene = renderer.scene
    times = np.linspace(0, 2.0, 401)
    path = trajectory.positions(times)
    assert np.all(path >= cfg.wall_margin - 1e-9) and np.all(path <= scene.room - cfg.wall_margin + 1e-9)
    for centre, r in zip(scene.pole_centre, scene.pole_radius, strict=True):
        assert np.hypot(*(path[:, :2] - centre).T).min() - r >= cfg.obstacle_clearance
    for centre, half, yaw in zip(scene.box_centre, scene.box_half, scene.box_yaw, strict=True):
        assert _distance_to_box(path, centre, half, yaw).min() >= cfg.obstacle_clearance
    speed = np.linalg.norm(np.diff(path, axis=0), axis=1) / np.diff(times)
    if motion == "drone":
        np.testing.assert_allclose(path[:, 2], cfg.drone_height)
        assert scene.n_poles >= 10 and scene.n_boxes == 0
        assert abs(speed.mean() - cfg.drone_speed) < 0.3 * cfg.drone_speed
        yaw = np.unwrap([np.arctan2(*trajectory.pose(t)[:2, 2][::-1]) for t in times])
        assert np.ptp(yaw) > 0.3  # it turns
        # It looks where it flies.
        forward = np.array([trajectory.pose(t)[:3, 2] for t in times[:-1]])
        heading = np.diff(path, axis=0) / np.linalg.norm(np.diff(path, axis=0), axis=1, keepdims=True)
        assert np.median(np.sum(forward * heading, axis=1)) > 0.99
    else:
        assert 0.3 * cfg.linear_speed < speed.mean() < 2 * cfg.linear_speed


def test_pose_is_a_continuous_function_of_time():
    _, trajectory, _, _ = build_world(SimConfig(), height=H, width=W, duration=1.0, seed=1)
    a, b = trajectory.pose(0.3), trajectory.pose(0.3 + 1e-7)
    assert np.abs(a - b).max() < 1e-5
    np.testing.assert_allclose(invert_pose(a) @ a, np.eye(4), atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"height": 0}, "height"),
        ({"width": 3.5}, "width"),
        ({"duration": -1.0}, "duration"),
        ({"seed": -2}, "seed"),
        ({"bin_duration": 0.0}, "bin_duration"),
    ],
)
def test_bad_arguments_name_the_field(kwargs, field):
    args = dict(KW, bin_cap=None, seed=0, duration=0.01)
    args.update(kwargs)
    with pytest.raises(EvdepthInputError, match=f"'{field}'"):
        simulate_sequence(SimConfig(), **args)


@pytest.mark.parametrize(
    "scene", sorted(s for s, (_, layout) in SCENE_FAMILIES.items() if layout not in FORWARD_LAYOUTS)
)  # those: test_sim_forward_worlds
def test_every_scene_family_simulates(scene):
    motion = "drone" if scene.startswith("forest") else "random6dof"
    seq = simulate_sequence(
        SimConfig(scene=scene, motion=motion),
        height=24,
        width=32,
        duration=0.02,
        bin_duration=0.01,
        bin_cap=None,
        seed=1,
    )
    assert seq.n_bins == 2 and np.all(seq.depth > 0) and len(seq.events) > 0
    seq.events.validate(24, 32)
