"""Small numpy helpers for rigid motions of the synthetic world (float64).

A pose is a 4 x 4 camera-to-world transform ``T = [R o; 0 1]``: ``X_world = R X_cam + o``.
"""

from __future__ import annotations

import numpy as np
import torch

from evdepth.geometry.rotation import matrix_to_pose

# Body frame (x forward, y left, z up) to camera frame (x right, y down, z forward): the columns are
# the camera axes expressed in body coordinates.
BODY_FROM_CAMERA = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def camera_rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """World-from-camera rotation (3, 3) of a camera with the given body attitude [rad].

    Yaw turns left about world z, pitch > 0 tilts the view down, roll > 0 banks right (body x).
    """
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll) @ BODY_FROM_CAMERA


def make_pose(rotation: np.ndarray, position: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rotation
    T[:3, 3] = position
    return T


def invert_pose(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms (..., 4, 4)."""
    R = T[..., :3, :3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ T[..., :3, 3:4])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def relative_poses(cam_pose: np.ndarray) -> np.ndarray:
    """Per bin j, the transform (n, 4, 4) mapping camera frame j + 1 into camera frame j (docs/design.md §5).

    Args:
        cam_pose: (n + 1, 4, 4) camera-to-world transforms at the bin edges.
    """
    return invert_pose(cam_pose[:-1]) @ cam_pose[1:]


def pose_vectors(transforms: np.ndarray) -> np.ndarray:
    """Rigid transforms (n, 4, 4) to (axis-angle omega [rad], translation) vectors (n, 6), float64."""
    return matrix_to_pose(torch.from_numpy(np.ascontiguousarray(transforms, dtype=np.float64))).numpy()
