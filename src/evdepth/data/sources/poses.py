"""Ground-truth camera poses of a recording at the bin edges, and the per-bin relative poses (§5).

Poses are camera-to-world transforms ``T = [R o; 0 1]`` (``X_world = R X_cam + o``). Between two recorded
poses, the rotation is interpolated on the geodesic (``R_k exp(α log(R_kᵀ R_k+1))``) and the position
linearly; outside the recorded span the nearest end pose is held (and the edges doing so are counted).
The relative pose of bin j maps a point in the camera frame at edge j + 1 into the frame at edge j:
``inv(T_j) T_j+1``, as the 6-vector (axis-angle ω [rad], translation t [m]) of docs/design.md §5.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from evdepth.errors import input_error
from evdepth.geometry.rotation import axis_angle_to_matrix, matrix_to_axis_angle, matrix_to_pose


@dataclass
class EdgePoses:
    """Camera-to-world poses at the bin edges.

    Attributes:
        cam_pose: (n + 1, 4, 4) float64 camera-to-world at every edge.
        rel_pose: (n, 6) float64 per bin j: (ω [rad], t [m]) mapping camera frame j + 1 into frame j.
        edges_outside: edges outside the recorded pose span (their pose is the nearest recorded one).
    """

    cam_pose: np.ndarray
    rel_pose: np.ndarray
    edges_outside: int


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (M, 3, 3) of unit quaternions ``q`` (M, 4) in (qx, qy, qz, qw) order (Hamilton)."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=1,
    )


def _check_poses(times: np.ndarray, poses: np.ndarray, source: str) -> tuple[np.ndarray, np.ndarray]:
    times = np.asarray(times, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    m = times.shape[0] if times.ndim == 1 else -1
    if m < 1 or poses.shape != (m, 4, 4):
        raise input_error(
            source, "poses", "times (M,) [s] and camera-to-world (M, 4, 4)", (times.shape, poses.shape)
        )
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(poses))):
        raise input_error(source, "poses", "finite pose times and matrices", "NaN or inf")
    if np.any(np.diff(times) <= 0):
        i = int(np.argmax(np.diff(times) <= 0))
        raise input_error(
            source,
            "pose_ts",
            "strictly increasing pose times",
            f"t[{i}]={times[i]!r} >= t[{i + 1}]={times[i + 1]!r}",
        )
    rot = poses[:, :3, :3]
    err = np.abs(np.swapaxes(rot, 1, 2) @ rot - np.eye(3)).max(axis=(1, 2))
    if np.any(err > 1e-3) or np.any(np.linalg.det(rot) <= 0):
        i = int(np.argmax((err > 1e-3) | (np.linalg.det(rot) <= 0)))
        raise input_error(
            source, "pose", "rigid transforms (rotation part orthonormal, det +1)", f"pose[{i}]"
        )
    return times, poses


def interpolate_poses(
    times: np.ndarray, poses: np.ndarray, query: np.ndarray, source: str
) -> tuple[np.ndarray, int]:
    """Poses (Q, 4, 4) at the ``query`` times (Q,) [s] and how many queries lie outside ``times``' span."""
    times, poses = _check_poses(times, poses, source)
    query = np.asarray(query, dtype=np.float64)
    outside = int(np.count_nonzero((query < times[0]) | (query > times[-1])))
    out = np.tile(np.eye(4), (query.shape[0], 1, 1))
    if times.shape[0] == 1:
        out[:] = poses[0]
        return out, outside
    k = np.clip(np.searchsorted(times, query, side="right") - 1, 0, times.shape[0] - 2)
    alpha = np.clip((query - times[k]) / (times[k + 1] - times[k]), 0.0, 1.0)
    r0, r1 = poses[k, :3, :3], poses[k + 1, :3, :3]
    delta = matrix_to_axis_angle(torch.from_numpy(np.swapaxes(r0, 1, 2) @ r1))
    step = axis_angle_to_matrix(delta * torch.from_numpy(alpha)[:, None]).numpy()
    out[:, :3, :3] = r0 @ step
    out[:, :3, 3] = (1 - alpha)[:, None] * poses[k, :3, 3] + alpha[:, None] * poses[k + 1, :3, 3]
    return out, outside


def edge_poses(times: np.ndarray, poses: np.ndarray, t_edges: np.ndarray, source: str) -> EdgePoses:
    """The :class:`EdgePoses` of bin edges ``t_edges`` (n + 1,) [s] from recorded poses (module docstring).

    Raises:
        EvdepthInputError: naming ``source``, when the poses do not overlap the edges' span at all (a clock
            offset between the ground truth and the events: every relative pose would be 0).
    """
    times = np.asarray(times, dtype=np.float64)
    if times.size and (times[-1] < t_edges[0] or times[0] > t_edges[-1]):
        raise input_error(
            source,
            "timestamps",
            f"poses overlapping the events' span [{float(t_edges[0])!r}, {float(t_edges[-1])!r}] s "
            "(the same clock)",
            f"poses in [{float(times[0])!r}, {float(times[-1])!r}] s",
        )
    cam_pose, outside = interpolate_poses(times, poses, t_edges, source)
    inv = np.zeros_like(cam_pose[:-1])
    rot_t = np.swapaxes(cam_pose[:-1, :3, :3], 1, 2)
    inv[:, :3, :3] = rot_t
    inv[:, :3, 3] = -(rot_t @ cam_pose[:-1, :3, 3:4])[..., 0]
    inv[:, 3, 3] = 1.0
    rel = inv @ cam_pose[1:]
    rel_pose = matrix_to_pose(torch.from_numpy(np.ascontiguousarray(rel))).numpy().reshape(len(rel), 6)
    return EdgePoses(cam_pose=cam_pose, rel_pose=rel_pose, edges_outside=outside)
