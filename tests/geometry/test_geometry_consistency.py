"""Geometric consistency loss (Bian et al. 2019; docs/design.md §5) on analytic plane scenes."""

import numpy as np
import pytest
import torch

from evdepth.errors import EvdepthInputError
from evdepth.geometry import (
    axis_angle_to_matrix,
    flow_from_depth_pose,
    geometric_consistency,
    make_intrinsics,
    matrix_to_pose,
    pixel_grid,
    pose_to_matrix,
    rigid_warp,
    sample_bilinear,
    window_geometric_consistency,
)
from evdepth.geometry.consistency import _FULL_SUPPORT, BORDER_TOLERANCE

F64 = torch.float64
K = make_intrinsics(fx=60.0, fy=60.0, cx=31.5, cy=23.5)
H, W = 48, 64


def plane_depth(normal: torch.Tensor, offset: float) -> torch.Tensor:
    """z-depth (1, H, W) of the plane n · X = offset seen through K."""
    grid = pixel_grid(H, W, dtype=F64)
    rays = torch.einsum(
        "ij,jhw->ihw",
        torch.linalg.inv(torch.from_numpy(K)),
        torch.cat([grid, torch.ones(1, H, W, dtype=F64)]),
    )
    return (offset / torch.einsum("i,ihw->hw", normal, rays))[None]


def plane_pair(pose: torch.Tensor, normal=(0.1, -0.15, 1.0), offset: float = 3.0):
    """Depth at edge j (earlier) and edge j + 1 (later) of one plane, given the pose j + 1 -> j."""
    n = torch.tensor(normal, dtype=F64)
    rotation, translation = axis_angle_to_matrix(pose[:3]), pose[3:]
    # X_j = R X_{j+1} + t:  n · X_j = d  <=>  (Rᵀ n) · X_{j+1} = d − n · t.
    return plane_depth(n, offset), plane_depth(rotation.T @ n, offset - float(n @ translation))


POSE = torch.tensor([0.02, -0.03, 0.015, 0.1, 0.05, 0.15], dtype=F64)


def test_consistent_plane_gives_near_zero_loss():
    earlier, later = plane_pair(POSE)
    result = geometric_consistency(later[None], earlier[None], POSE[None], K)
    assert result.valid.shape == (1, 1, H, W) and result.valid.dtype == torch.bool
    assert result.valid.float().mean() > 0.7
    # The only error is the bilinear interpolation of the (non-linear in x) plane depth.
    assert result.loss < 1e-5


def test_the_inverse_pose_convention_is_inconsistent():
    earlier, later = plane_pair(POSE)
    inverse = matrix_to_pose(torch.linalg.inv(pose_to_matrix(POSE)))
    right = geometric_consistency(later[None], earlier[None], POSE[None], K).loss
    wrong = geometric_consistency(later[None], earlier[None], inverse[None], K).loss
    assert wrong > 100 * right and wrong > 1e-3


def test_loss_grows_with_inconsistency():
    earlier, later = plane_pair(POSE)
    losses = [
        geometric_consistency(later[None] * s, earlier[None], POSE[None], K).loss.item()
        for s in (1.0, 1.05, 1.2, 1.5)
    ]
    assert losses == sorted(losses) and losses[-1] > 0.1


def test_exact_value_for_constant_depths_without_motion():
    result = geometric_consistency(
        torch.full((2, 1, H, W), 2.0), torch.ones(2, 1, H, W), torch.zeros(2, 6), K
    )
    assert result.valid.all()
    torch.testing.assert_close(result.loss, torch.tensor(1 / 3))


def test_valid_mask_is_projection_inside_the_image():
    depth = torch.full((1, 1, H, W), 2.0, dtype=F64)
    pose = torch.tensor([[0, 0, 0, 0.25, -0.1, 0]], dtype=F64)  # shifts by 7.5 px left, 3 px down
    result = geometric_consistency(depth, depth, pose, K)
    projected = pixel_grid(H, W, dtype=F64) - flow_from_depth_pose(depth, pose, K)[0]
    tol = BORDER_TOLERANCE
    x, y = projected
    inside = (x >= -tol) & (x <= W - 1 + tol) & (y >= -tol) & (y <= H - 1 + tol)
    assert torch.equal(result.valid[0, 0], inside)
    assert 0 < inside.float().mean() < 1
    assert result.difference[~result.valid].abs().max() == 0


def test_invalid_ground_truth_is_excluded():
    earlier, later = plane_pair(POSE)
    earlier[:, 10:20, 20:40] = 0  # 0 marks invalid GT depth
    result = geometric_consistency(later[None], earlier[None], POSE[None], K)
    projected = pixel_grid(H, W, dtype=F64) - flow_from_depth_pose(later[None], POSE[None], K)[0]
    x, y = projected
    # Bilinear corners around x' reach the hole (columns 20..39, rows 10..19) iff 19 < x' < 40, 9 < y' < 20
    # (a margin allows for corner weights below the support tolerance).
    margin = 1e-3
    touches_hole = (x > 19 + margin) & (x < 40 - margin) & (y > 9 + margin) & (y < 20 - margin)
    assert touches_hole.sum() > 100
    assert not (result.valid[0, 0] & touches_hole).any()
    assert result.valid.float().mean() > 0.7 and result.loss < 1e-5


@pytest.mark.parametrize("dtype", [torch.float32, F64])
def test_all_valid_depth_has_full_support_everywhere(dtype):
    # The CPU skips the support sampling when every earlier depth is positive (an accelerator samples
    # instead, to avoid a host synchronisation): the two give the same valid set only if the sampled support
    # of an all-valid map passes the threshold at every projection, off-image ones included.
    generator = torch.Generator().manual_seed(3)
    depth = (0.5 + 3 * torch.rand(2, 1, H, W, generator=generator)).to(dtype)
    pose = torch.tensor(
        [[0.02, -0.03, 0.01, 0.4, -0.2, 0.3], [-0.05, 0.04, 0.0, -0.3, 0.25, -0.2]], dtype=dtype
    )
    pixels, _ = rigid_warp(depth, pose, K)
    support = sample_bilinear(torch.ones_like(depth), pixels)
    assert (support >= _FULL_SUPPORT).all()
    x, y = pixels[:, 0], pixels[:, 1]
    assert ((x < 0) | (x > W - 1) | (y < 0) | (y > H - 1)).any()  # some projections leave the image


@pytest.mark.parametrize("translation_z", [0.0, 0.05])
@pytest.mark.parametrize("depth_value", [0.0, 1e-8, 1e-5])
def test_gradients_are_finite_for_depths_near_zero(depth_value, translation_z):
    later = torch.full((1, 1, H, W), depth_value, requires_grad=True)
    earlier = torch.full((1, 1, H, W), depth_value, requires_grad=True)
    pose = torch.tensor([[0.01, 0.0, 0.0, 0.0, 0.0, translation_z]], requires_grad=True)
    result = geometric_consistency(later, earlier, pose, K)
    assert torch.isfinite(result.loss)
    result.loss.backward()
    for grad in (later.grad, earlier.grad, pose.grad):
        assert grad is not None and torch.isfinite(grad).all()


def test_no_valid_pixels_gives_zero_loss():
    depth = torch.ones(1, 1, H, W, requires_grad=True)
    pose = torch.tensor([[0, 0, 0, 0, 0, -5.0]])  # every point ends up behind the camera
    result = geometric_consistency(depth, depth, pose, K)
    assert not result.valid.any() and result.loss == 0
    result.loss.backward()
    assert torch.isfinite(depth.grad).all()


def test_window_form_uses_consecutive_pairs():
    g = torch.Generator().manual_seed(0)
    depths = 1 + torch.rand(2, 4, 1, H, W, generator=g, dtype=F64)
    poses = 0.03 * torch.randn(2, 4, 6, generator=g, dtype=F64)
    k_batch = torch.from_numpy(np.stack([K, make_intrinsics(50.0, 52.0, 30.0, 22.0)]))
    result = window_geometric_consistency(depths, poses, k_batch)
    assert result.difference.shape == (2, 3, 1, H, W)
    total, count = 0.0, 0
    for b in range(2):
        for k in range(1, 4):
            pair = geometric_consistency(depths[b, k], depths[b, k - 1], poses[b, k], k_batch[b])
            torch.testing.assert_close(result.difference[b, k - 1], pair.difference)
            total, count = total + pair.difference.sum(), count + pair.valid.sum()
    torch.testing.assert_close(result.loss, total / count)


def test_window_of_consistent_planes():
    poses = torch.stack([POSE, POSE * 0.5, -POSE])
    depths = []
    normal, offset = torch.tensor([0.1, -0.15, 1.0], dtype=F64), 3.0
    for pose in poses:  # walk the plane forward through each bin's motion
        depths.append(plane_depth(normal, offset))
        rotation = axis_angle_to_matrix(pose[:3])
        normal, offset = rotation.T @ normal, offset - float(normal @ pose[3:])
    depths.append(plane_depth(normal, offset))
    # depths[k] is at edge k; the network's window holds edges 1..T with poses of bins 0..T-1.
    window = torch.stack(depths[1:])[None]
    result = window_geometric_consistency(window, poses[None], K)
    assert result.valid.float().mean() > 0.7 and result.loss < 1e-5


def test_bad_shapes_are_rejected():
    with pytest.raises(EvdepthInputError, match="depth_earlier"):
        geometric_consistency(torch.ones(1, 1, H, W), torch.ones(1, 1, H, W + 8), torch.zeros(1, 6), K)
    with pytest.raises(EvdepthInputError, match="depths"):
        window_geometric_consistency(torch.ones(1, 1, 1, H, W), torch.zeros(1, 1, 6), K)


def test_inverse_pose_undoes_the_pose():
    from evdepth.geometry.consistency import inverse_pose

    composed = pose_to_matrix(POSE) @ pose_to_matrix(inverse_pose(POSE))
    torch.testing.assert_close(composed, torch.eye(4, dtype=F64), atol=1e-12, rtol=0)


@pytest.mark.parametrize("direction", ["earlier_to_later", "later_to_earlier"])
def test_both_directions_vanish_on_a_consistent_pair_and_differ_otherwise(direction):
    earlier, later = plane_pair(POSE)
    depths = torch.stack([earlier, later])[None]  # (1, T=2, 1, H, W): edge j, then edge j + 1
    poses = torch.stack([torch.zeros(6, dtype=F64), POSE])[None]  # pose of bin 1: edge 2 -> edge 1
    result = window_geometric_consistency(depths, poses, K, direction=direction)
    assert result.loss < 1e-5 and result.valid.float().mean() > 0.7
    # The paper's D_{0→1}: the earlier map projected into the later view, D'_1 sampled there, by hand.
    if direction == "earlier_to_later":
        from evdepth.geometry.consistency import inverse_pose

        by_hand = geometric_consistency(earlier[None], later[None], inverse_pose(POSE)[None], K)
        torch.testing.assert_close(result.difference[:, 0], by_hand.difference)
    scaled = torch.stack([earlier, 1.3 * later])[None]  # inconsistent scale: the directions disagree
    forward = window_geometric_consistency(scaled, poses, K, direction="earlier_to_later").loss
    backward = window_geometric_consistency(scaled, poses, K, direction="later_to_earlier").loss
    assert forward > 1e-2 and backward > 1e-2 and not torch.isclose(forward, backward)


def test_an_unknown_direction_is_named():
    earlier, later = plane_pair(POSE)
    depths = torch.stack([earlier, later])[None]
    with pytest.raises(EvdepthInputError, match=r"loss\.geo_direction.*'sideways'|sideways"):
        window_geometric_consistency(depths, torch.zeros(1, 2, 6, dtype=F64), K, direction="sideways")
