"""flow_from_depth_pose and the consistency loss against the synthetic world's ground truth.

The simulator's ``flow_bwd`` is exactly what docs/design.md §5 defines (back-project the depth at edge j + 1,
map with the relative pose, project), negated, so the two must agree to float error. Its forward
``flow`` is the true displacement from edge j to j + 1 sampled on the grid at edge j, whereas the
depth-pose flow lives on the grid at edge j + 1: they agree to first order in the motion only. The
difference is ~ |u| · |∇u| (a few hundredths of a pixel here) except at occlusion boundaries, where a
pixel at edge j and the same pixel at edge j + 1 see different surfaces; hence the percentile bounds.
"""

import pytest
import torch

from evdepth.geometry import flow_from_depth_pose, geometric_consistency, matrix_to_pose, pose_to_matrix
from evdepth.sim.config import SimConfig
from evdepth.sim.world import simulate_sequence


@pytest.fixture(scope="module")
def sequence():
    return simulate_sequence(
        SimConfig(), height=48, width=64, duration=0.06, bin_duration=0.01, bin_cap=None, seed=3
    )


def gt_tensors(sequence):
    depth = torch.from_numpy(sequence.depth).double()[:, None]  # (n + 1, 1, H, W), edges
    pose = torch.from_numpy(sequence.rel_pose).double()  # (n, 6), bin j: edge j + 1 -> edge j
    return depth, pose


def test_negated_depth_pose_flow_equals_the_backward_gt_flow(sequence):
    depth, pose = gt_tensors(sequence)
    flow = flow_from_depth_pose(depth[1:], pose, sequence.K)
    valid = (depth[1:] > 0).expand_as(flow)
    assert valid.float().mean() > 0.9
    backward = torch.from_numpy(sequence.flow_bwd).double()
    # float32 storage of depth, pose and flow: |error| << 1e-4 px for flows of about 1 px.
    torch.testing.assert_close(-flow[valid], backward[valid], atol=1e-4, rtol=0)


def test_depth_pose_flow_is_the_forward_gt_flow_to_first_order(sequence):
    depth, pose = gt_tensors(sequence)
    flow = flow_from_depth_pose(depth[1:], pose, sequence.K)
    forward = torch.from_numpy(sequence.flow).double()
    valid = ((depth[1:] > 0) & (depth[:-1] > 0))[:, 0]
    error = (flow - forward).norm(dim=1)[valid]
    magnitude = forward.norm(dim=1)[valid]
    assert magnitude.median() > 0.2  # the check is not vacuous
    assert error.median() < 0.05 * magnitude.median()
    assert torch.quantile(error, 0.95) < 0.1


def test_gt_depths_and_poses_are_geometrically_consistent(sequence):
    """Typical pixels are consistent to < 0.1 %; the mean is dominated by the few pixels whose bilinear
    sample straddles a depth discontinuity (poles, box edges at 48 x 64), so medians are compared."""
    depth, pose = gt_tensors(sequence)

    def median_difference(p: torch.Tensor) -> float:
        result = geometric_consistency(depth[1:], depth[:-1], p, sequence.K)
        assert result.valid.float().mean() > 0.8
        return result.difference[result.valid].median().item()

    right = median_difference(pose)
    assert right < 1e-3
    assert median_difference(torch.zeros_like(pose)) > 5 * right
    assert median_difference(matrix_to_pose(torch.linalg.inv(pose_to_matrix(pose)))) > 5 * right
