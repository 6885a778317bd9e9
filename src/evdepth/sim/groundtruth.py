"""Exact ground truth of the synthetic world at bin edges: depth, poses, relative poses, optical flow."""

from __future__ import annotations

import numpy as np

from evdepth.events.sequence import GroundTruth
from evdepth.sim.camera import RayGrid
from evdepth.sim.render import Renderer
from evdepth.sim.rigid import invert_pose, pose_vectors, relative_poses
from evdepth.sim.trajectory import Trajectory

# Points at or closer than this to the camera plane [m] have no defined projection (flow 0).
_MIN_DEPTH = 1e-6


def rigid_flow(depth: np.ndarray, transform: np.ndarray, grid: RayGrid, K: np.ndarray) -> np.ndarray:
    """Image motion (2, H, W) [px] of the points seen with ``depth`` (H, W) under ``transform`` (4, 4).

    Each pixel is back-projected with its depth, mapped by ``transform`` (source camera -> target camera)
    and projected with K; the flow is the target pixel minus the source pixel. Pixels with depth 0 or
    whose point does not lie in front of the target camera get flow 0.
    """
    X = grid.X[None, :].astype(np.float64)
    Y = grid.Y[:, None].astype(np.float64)
    z = depth.astype(np.float64)
    m = transform
    # q = R (z X, z Y, z) + t, with the ray part (R (X, Y, 1)) formed on the small row/column vectors.
    qx = z * ((m[0, 0] * X + m[0, 2]) + m[0, 1] * Y) + m[0, 3]
    qy = z * ((m[1, 0] * X + m[1, 2]) + m[1, 1] * Y) + m[1, 3]
    qz = z * ((m[2, 0] * X + m[2, 2]) + m[2, 1] * Y) + m[2, 3]
    valid = (z > 0) & (qz > _MIN_DEPTH)
    qz = np.where(valid, qz, 1.0)
    u = K[0, 0] * (qx / qz - X)
    v = K[1, 1] * (qy / qz - Y)
    return (np.stack([u, v]) * valid).astype(np.float32)


def ground_truth(
    renderer: Renderer, trajectory: Trajectory, K: np.ndarray, t_edges: np.ndarray
) -> GroundTruth:
    """Ground truth at the actual bin edges ``t_edges`` (n + 1,) [s], rendered on the pixel-centre grid.

    Every field of :class:`~evdepth.events.sequence.GroundTruth` is set, in its documented shape and dtype.
    """
    grid = RayGrid.for_image(K, renderer.height, renderer.width, 1)
    cam_pose = np.array([trajectory.pose(float(t)) for t in t_edges])
    depth = np.array([renderer.depth(T, grid) for T in cam_pose], dtype=np.float32)
    rel = relative_poses(cam_pose)  # camera j + 1 -> camera j
    flow = np.array([rigid_flow(depth[j], invert_pose(rel[j]), grid, K) for j in range(len(rel))])
    flow_bwd = np.array([rigid_flow(depth[j + 1], rel[j], grid, K) for j in range(len(rel))])
    shape = (len(rel), 2, renderer.height, renderer.width)
    return GroundTruth(
        depth=depth,
        cam_pose=cam_pose,
        rel_pose=pose_vectors(rel).astype(np.float32).reshape(len(rel), 6),
        flow=flow.astype(np.float32).reshape(shape),
        flow_bwd=flow_bwd.astype(np.float32).reshape(shape),
    )
