"""flow_from_depth_pose (docs/design.md §5) against per-pixel references and the motion-field structure."""

import cv2
import numpy as np
import pytest
import torch

from evdepth.errors import EvdepthInputError
from evdepth.geometry import backproject, flow_from_depth_pose, make_intrinsics, pixel_grid, project

F64 = torch.float64
K = make_intrinsics(fx=80.0, fy=75.0, cx=23.5, cy=15.2)
H, W = 32, 48


def random_depth(batch: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return 1 + 4 * torch.rand(batch, 1, H, W, generator=g, dtype=F64)


def reference_flow(depth: np.ndarray, pose: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Per-pixel loop: back-project with D, X' = R X + t, project, u = x − x'. depth (H, W) -> (2, H, W)."""
    rotation, _ = cv2.Rodrigues(pose[:3])
    k_inv = np.linalg.inv(K)
    flow = np.zeros((2, *depth.shape))
    for y in range(depth.shape[0]):
        for x in range(depth.shape[1]):
            point = rotation @ (depth[y, x] * k_inv @ np.array([x, y, 1.0])) + pose[3:]
            image = K @ point
            flow[:, y, x] = np.array([x, y]) - image[:2] / image[2]
    return flow


def test_pixel_grid_convention():
    grid = pixel_grid(3, 4)
    assert grid.shape == (2, 3, 4)
    assert grid[0, 2, 3] == 3 and grid[1, 2, 3] == 2 and grid[:, 0, 0].tolist() == [0, 0]


def test_backproject_then_project_is_identity():
    depth = random_depth(2, 0)
    pixels, z = project(backproject(depth, K), K)
    torch.testing.assert_close(pixels, pixel_grid(H, W, dtype=F64).expand(2, 2, H, W))
    torch.testing.assert_close(z, depth)


def test_matches_per_pixel_reference():
    depth = random_depth(2, 1)
    pose = torch.tensor(
        [[0.02, -0.03, 0.01, 0.1, -0.05, 0.2], [-0.05, 0.01, 0.04, -0.2, 0.1, -0.1]], dtype=F64
    )
    flow = flow_from_depth_pose(depth, pose, K)
    assert flow.shape == (2, 2, H, W)
    for b in range(2):
        expected = reference_flow(depth[b, 0].numpy(), pose[b].numpy(), K)
        np.testing.assert_allclose(flow[b].numpy(), expected, atol=1e-10)


def test_zero_motion_gives_zero_flow():
    flow = flow_from_depth_pose(random_depth(3, 2).float(), torch.zeros(3, 6), K)
    assert flow.abs().max() < 1e-4


def test_pure_rotation_is_depth_independent_homography():
    pose = torch.tensor([[0.03, -0.02, 0.05, 0, 0, 0]], dtype=F64)
    flow_a = flow_from_depth_pose(random_depth(1, 3), pose, K)
    flow_b = flow_from_depth_pose(random_depth(1, 4) * 10, pose, K)
    torch.testing.assert_close(flow_a, flow_b)
    # x' ~ K R K^-1 x (infinite homography).
    rotation, _ = cv2.Rodrigues(pose[0, :3].numpy())
    homography = K @ rotation @ np.linalg.inv(K)
    x, y = 7.0, 21.0
    image = homography @ np.array([x, y, 1.0])
    np.testing.assert_allclose(
        flow_a[0, :, 21, 7].numpy(), np.array([x, y]) - image[:2] / image[2], atol=1e-12
    )


def test_pure_lateral_translation_scales_with_inverse_depth():
    depth = random_depth(1, 5)
    pose = torch.tensor([[0, 0, 0, 0.1, -0.05, 0]], dtype=F64)
    flow = flow_from_depth_pose(depth, pose, K)
    # x' = x + fx tx / D, so u = −fx tx / D exactly when tz = 0.
    torch.testing.assert_close(flow[:, 0:1], -80.0 * 0.1 / depth)
    torch.testing.assert_close(flow[:, 1:2], 75.0 * 0.05 / depth)
    torch.testing.assert_close(flow_from_depth_pose(2 * depth, pose, K), flow / 2)


def test_forward_translation_expands_from_the_principal_point():
    # The camera moves forward: a point at edge j + 1 was farther away at edge j (tz > 0).
    pose = torch.tensor([[0, 0, 0, 0, 0, 0.1]], dtype=F64)
    flow = flow_from_depth_pose(torch.ones(1, 1, H, W, dtype=F64), pose, K)
    grid = pixel_grid(H, W, dtype=F64)
    offset = grid - torch.tensor([23.5, 15.2], dtype=F64)[:, None, None]
    torch.testing.assert_close(flow[0], offset * (1 - 1 / 1.1))


def test_batched_intrinsics_and_window_form():
    depth = random_depth(6, 6).reshape(2, 3, 1, H, W)
    pose = 0.05 * torch.randn(2, 3, 6, generator=torch.Generator().manual_seed(0), dtype=F64)
    k_batch = np.stack([K, make_intrinsics(60.0, 61.0, 20.0, 14.0)])
    flow = flow_from_depth_pose(depth, pose, torch.from_numpy(k_batch))
    assert flow.shape == (2, 3, 2, H, W)
    for b in range(2):
        for t in range(3):
            torch.testing.assert_close(flow[b, t], flow_from_depth_pose(depth[b, t], pose[b, t], k_batch[b]))


@pytest.mark.parametrize("depth_value", [0.0, 1e-9, 1e-4])
def test_gradients_are_finite_for_depths_near_zero(depth_value):
    depth = torch.full((2, 1, H, W), depth_value, requires_grad=True)
    pose = torch.tensor(
        [[0.01, 0.02, 0.0, 0.1, 0.0, 0.0], [0.0, 0.0, 0.01, 0.0, 0.0, -0.1]], requires_grad=True
    )
    flow = flow_from_depth_pose(depth, pose, K)
    assert torch.isfinite(flow).all()
    flow.square().mean().backward()
    assert torch.isfinite(depth.grad).all() and torch.isfinite(pose.grad).all()


def test_bad_shapes_are_rejected():
    with pytest.raises(EvdepthInputError, match="pose"):
        flow_from_depth_pose(torch.ones(2, 1, H, W), torch.zeros(3, 6), K)
    with pytest.raises(EvdepthInputError, match="depth"):
        flow_from_depth_pose(torch.ones(2, 2, H, W), torch.zeros(2, 6), K)
    with pytest.raises(EvdepthInputError, match="'K'"):
        flow_from_depth_pose(torch.ones(2, 1, H, W), torch.zeros(2, 6), np.eye(4))
