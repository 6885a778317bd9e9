"""Renderer, scene ray casting and textures of the synthetic world against analytic references."""

import dataclasses

import cv2
import numpy as np
import pytest

from evdepth.sim.camera import RayGrid, pinhole_intrinsics
from evdepth.sim.config import SimConfig
from evdepth.sim.groundtruth import ground_truth
from evdepth.sim.render import Renderer
from evdepth.sim.rigid import camera_rotation, make_pose
from evdepth.sim.scene import build_scene, cast_rays
from evdepth.sim.textures import MipTexture, checker_texture, noise_texture, stripes_texture
from evdepth.sim.world import build_world

H, W = 32, 40


def empty_room(**overrides):
    cfg = SimConfig(n_boxes=0, n_poles=0, **overrides)
    scene = build_scene(cfg, np.array([[4.0, 3.0, 1.5]]), np.random.default_rng(0))
    return cfg, scene


def with_obstacles(scene, poles=(), boxes=()):
    """The scene with the given poles ((x, y, r), ...) and boxes ((centre, half, yaw), ...) added."""
    n_extra = 6 * len(boxes) + len(poles)
    table = np.concatenate([scene.surface_table, np.tile(scene.surface_table[:1], (n_extra, 1))])
    return dataclasses.replace(
        scene,
        box_centre=np.array([b[0] for b in boxes], float).reshape(-1, 3),
        box_half=np.array([b[1] for b in boxes], float).reshape(-1, 3),
        box_yaw=np.array([b[2] for b in boxes], float),
        pole_centre=np.array([p[:2] for p in poles], float).reshape(-1, 2),
        pole_radius=np.array([p[2] for p in poles], float),
        pole_map=np.tile([0.0, 10.0, 0.0, 0.0], (len(poles), 1)),
        surface_table=table,
    )


def rays_world(K, pose):
    cols, rows = np.meshgrid(np.arange(W), np.arange(H))
    X = (cols - K[0, 2]) / K[0, 0]
    Y = (rows - K[1, 2]) / K[1, 1]
    d_cam = np.stack([X, Y, np.ones_like(X)], -1)
    return d_cam, d_cam @ pose[:3, :3].T


def room_depth(origin, d, room):
    """Nearest positive intersection of rays (origin + t d) with the six room planes (float64)."""
    best = np.full(d.shape[:-1], np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis in range(3):
            for plane in (0.0, room[axis]):
                t = (plane - origin[axis]) / d[..., axis]
                best = np.where((t > 0) & (t < best), t, best)
    return best


def test_intrinsics_give_the_requested_field_of_view():
    K = pinhole_intrinsics(128, 160, 90.0)
    assert K[0, 0] == pytest.approx(80.0) and K[1, 1] == pytest.approx(80.0)
    assert (K[0, 2], K[1, 2]) == (79.5, 63.5)


def test_camera_axes_are_opencv():
    R = camera_rotation(0.0, 0.0, 0.0)
    # z forward = world x (body forward), x right = world -y, y down = world -z.
    np.testing.assert_allclose(R @ [0, 0, 1], [1, 0, 0])
    np.testing.assert_allclose(R @ [1, 0, 0], [0, -1, 0])
    np.testing.assert_allclose(R @ [0, 1, 0], [0, 0, -1])
    # pitch > 0 looks down.
    assert (camera_rotation(0.0, 0.3, 0.0) @ [0, 0, 1])[2] < 0


def test_depth_of_a_fronto_parallel_wall_is_its_distance():
    cfg, scene = empty_room()
    K = pinhole_intrinsics(H, W, cfg.fov_deg)
    pose = make_pose(camera_rotation(0.0, 0.0, 0.0), np.array([6.5, 3.0, 1.5]))
    hit = cast_rays(scene, pose[:3, :3], pose[:3, 3], RayGrid.for_image(K, H, W))
    assert np.all(hit.surface == 1)  # the wall at x = room_length
    np.testing.assert_allclose(hit.depth, 1.5, rtol=1e-6)


def test_depth_of_an_oblique_wall_matches_the_ray_plane_intersection():
    cfg, scene = empty_room()
    K = pinhole_intrinsics(H, W, cfg.fov_deg)
    pose = make_pose(camera_rotation(0.35, 0.17, -0.1), np.array([7.0, 3.2, 1.4]))
    hit = cast_rays(scene, pose[:3, :3], pose[:3, 3], RayGrid.for_image(K, H, W))
    d_cam, d_world = rays_world(K, pose)
    # Plane x = L in camera coordinates: (R^T e_x) . X_cam = L - o_x, and X_cam = z (X, Y, 1).
    normal_cam = pose[:3, :3].T @ [1.0, 0.0, 0.0]
    wall = (cfg.room_length - pose[0, 3]) / (d_cam @ normal_cam)
    # The floor z = 0 the same way; the nearest of the two positive intersections is seen.
    floor_normal = pose[:3, :3].T @ [0.0, 0.0, 1.0]
    with np.errstate(divide="ignore"):
        floor = (0.0 - pose[2, 3]) / (d_cam @ floor_normal)
    floor = np.where(floor > 0, floor, np.inf)
    expected = np.minimum(wall, floor)
    assert wall.std() > 0.05 and 0.5 < np.mean(hit.surface == 1) < 1  # oblique, and both planes seen
    np.testing.assert_array_equal(hit.surface == 4, floor < wall)
    np.testing.assert_allclose(hit.depth, expected, rtol=2e-6)
    points = pose[:3, 3] + hit.depth[..., None] * d_world
    on_wall = hit.surface == 1
    np.testing.assert_allclose(points[on_wall][:, 0], cfg.room_length, atol=1e-5)
    np.testing.assert_allclose(points[~on_wall][:, 2], 0.0, atol=1e-5)


def test_pole_and_box_occlude_the_wall_with_exact_depth():
    cfg, scene = empty_room()
    pole = (7.0, 3.4, 0.2)
    box = (np.array([6.5, 2.4, 0.6]), np.array([0.3, 0.25, 0.6]), 0.0)
    scene = with_obstacles(scene, poles=[pole], boxes=[box])
    K = pinhole_intrinsics(H, W, cfg.fov_deg)
    origin = np.array([5.0, 3.0, 1.0])
    pose = make_pose(camera_rotation(0.0, 0.0, 0.0), origin)
    hit = cast_rays(scene, pose[:3, :3], pose[:3, 3], RayGrid.for_image(K, H, W))
    _, d = rays_world(K, pose)
    # Independent float64 references: ray-cylinder quadratic; the box's front face x = 6.2.
    ox, oy = origin[0] - pole[0], origin[1] - pole[1]
    a = d[..., 0] ** 2 + d[..., 1] ** 2
    b = 2 * (ox * d[..., 0] + oy * d[..., 1])
    c = ox * ox + oy * oy - pole[2] ** 2
    disc = b * b - 4 * a * c
    t_pole = np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):  # axis-aligned slab test, float64
        lo = (box[0] - box[1] - origin) / d
        hi = (box[0] + box[1] - origin) / d
    t_in, t_out = np.minimum(lo, hi).max(-1), np.maximum(lo, hi).min(-1)
    on_box = (t_in <= t_out) & (t_in > 0)
    t_box = np.where(on_box, t_in, np.inf)
    t_wall = room_depth(origin, d, scene.room)
    expected = np.minimum(np.minimum(t_pole, t_box), t_wall)
    assert np.isfinite(t_pole).sum() > 20 and on_box.sum() > 20
    np.testing.assert_allclose(hit.depth, expected, rtol=1e-5)
    np.testing.assert_array_equal(hit.surface == scene.first_pole_id, t_pole < np.minimum(t_box, t_wall))
    front_face = np.isfinite(t_box) & (t_box < t_pole) & (np.argmax(np.minimum(lo, hi), -1) == 0)
    assert front_face.sum() > 10 and np.all(hit.surface[front_face] == 6)  # box 0, face at -x


def test_mip_texture_is_exact_at_texel_centres_wraps_and_averages_levels():
    image = noise_texture(64, 0.01, 1.0, 0.03, 0.5, np.random.default_rng(1))
    mip = MipTexture(image)
    rows, cols = np.meshgrid(np.arange(64), np.arange(64), indexing="ij")
    s, t = (cols + 0.5).astype(np.float32), (rows + 0.5).astype(np.float32)
    zero = np.zeros_like(s)
    np.testing.assert_allclose(mip.sample(s, t, zero), image, atol=1e-6)
    np.testing.assert_allclose(mip.sample(s + 64 * 3, t - 64 * 5, zero), image, atol=1e-6)
    level1 = 0.25 * (image[0::2, 0::2] + image[1::2, 0::2] + image[0::2, 1::2] + image[1::2, 1::2])
    s1, t1 = s[0::2, 0::2] + 0.5, t[0::2, 0::2] + 0.5
    np.testing.assert_allclose(mip.sample(s1, t1, np.ones_like(s1)), level1, atol=1e-6)
    half = mip.sample(s1, t1, np.full_like(s1, 0.5))
    np.testing.assert_allclose(half, 0.5 * level1 + 0.5 * mip.sample(s1, t1, np.zeros_like(s1)), atol=1e-6)


def test_checker_and_stripes_are_exact_box_filtered_square_waves():
    n, texel = 64, 0.01
    checker = checker_texture(n, texel, 0.08, edge=0.0)  # 8 texel squares, one-texel box filter
    assert set(np.unique(checker)) == {0.0, 1.0}
    assert checker[0, 0] != checker[0, 8] and checker[0, 0] == checker[8, 8]
    soft = stripes_texture(n, texel, 0.16, edge=0.04)  # 4 texel edges
    assert 0.0 <= soft.min() and soft.max() <= 1.0
    assert soft.mean() == pytest.approx(0.5, abs=1e-6)
    ramp = soft[0]
    assert np.count_nonzero((ramp > 0.01) & (ramp < 0.99)) == 4 * 8  # 4 texels per edge, 8 edges


def test_noise_texture_tiles_and_spans_the_range():
    image = noise_texture(128, 0.01, 1.0, 0.04, 0.6, np.random.default_rng(2))
    assert 0.0 <= image.min() and image.max() <= 1.0 and image.max() - image.min() > 0.8
    seam = np.abs(image[:, 0] - image[:, -1]).mean()
    inner = np.abs(np.diff(image, axis=1)).mean()
    assert seam < 1.5 * inner


def test_gt_flow_moves_the_rendered_texture():
    """Warping the render at t + dt by the GT flow reproduces the render at t on textured pixels."""
    cfg = SimConfig()
    renderer, trajectory, K, _ = build_world(cfg, height=48, width=64, duration=0.2, seed=5)
    edges = np.array([0.1, 0.12])
    gt = ground_truth(renderer, trajectory, K, edges)
    f0 = renderer.render(trajectory.pose(edges[0]))
    f1 = renderer.render(trajectory.pose(edges[1]))
    cols, rows = np.meshgrid(np.arange(64, dtype=np.float32), np.arange(48, dtype=np.float32))
    flow = gt.flow[0]
    warped = cv2.remap(f1.log_intensity.astype(np.float32), cols + flow[0], rows + flow[1], cv2.INTER_LINEAR)
    # Textured pixels whose point stays on the same surface, away from the image border.
    target_col, target_row = np.rint(cols + flow[0]).astype(int), np.rint(rows + flow[1]).astype(int)
    inside = (cols + flow[0] > 1) & (cols + flow[0] < 62) & (rows + flow[1] > 1) & (rows + flow[1] < 46)
    same = np.zeros_like(inside)
    same[inside] = f1.hit.surface[target_row[inside], target_col[inside]] == f0.hit.surface[inside]
    gradient = np.hypot(*np.gradient(f0.log_intensity))
    mask = same & (gradient > np.percentile(gradient, 50))
    assert np.hypot(flow[0], flow[1])[mask].mean() > 1.0  # the motion is not negligible
    err_warped = np.abs(warped - f0.log_intensity)[mask]
    err_static = np.abs(f1.log_intensity - f0.log_intensity)[mask]
    assert np.median(err_warped) < 0.2 * np.median(err_static)
    # The GT flow beats slightly wrong flows: it is the texture's displacement, not just close to it.
    for scale in (0.9, 1.1):
        wrong = cv2.remap(
            f1.log_intensity.astype(np.float32),
            cols + scale * flow[0],
            rows + scale * flow[1],
            cv2.INTER_LINEAR,
        )
        assert np.median(err_warped) < 0.7 * np.median(np.abs(wrong - f0.log_intensity)[mask])


def test_supersampling_renders_the_mean_of_subpixel_intensities():
    cfg = SimConfig(supersample=2)
    renderer, trajectory, K, _ = build_world(cfg, height=H, width=W, duration=0.1, seed=1)
    frame = renderer.render(trajectory.pose(0.05))
    assert frame.log_intensity.shape == (H, W) and frame.hit.depth.shape == (2 * H, 2 * W)
    sharp = Renderer(renderer.scene, renderer.texture, K, H, W, SimConfig())
    difference = np.abs(sharp.render(trajectory.pose(0.05)).log_intensity - frame.log_intensity)
    assert 0 < np.median(difference) < 0.1
