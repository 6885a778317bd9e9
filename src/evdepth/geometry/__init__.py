"""Camera geometry: rotations, pinhole projection, depth+pose -> flow, geometric consistency, intrinsics.

Conventions (docs/design.md §5): pixel centres at integer coordinates (x = column, y = row); K rectified
pinhole; a bin's depth is at its end edge j + 1 and its pose (ω, t) maps the camera frame at edge
j + 1 into the frame at edge j; flow is in pixels per bin.
"""

from evdepth.geometry.consistency import (
    GeometricConsistency,
    geometric_consistency,
    sample_bilinear,
    window_geometric_consistency,
)
from evdepth.geometry.flow import flow_from_depth_pose, rigid_warp
from evdepth.geometry.intrinsics import crop_intrinsics, flip_intrinsics, make_intrinsics, resize_intrinsics
from evdepth.geometry.projection import (
    backproject,
    broadcast_intrinsics,
    pixel_grid,
    project,
    transform_points,
)
from evdepth.geometry.rotation import (
    axis_angle_to_matrix,
    matrix_to_axis_angle,
    matrix_to_pose,
    matrix_to_quaternion,
    pose_to_matrix,
    quaternion_to_axis_angle,
    skew,
)

__all__ = [
    "GeometricConsistency",
    "axis_angle_to_matrix",
    "backproject",
    "broadcast_intrinsics",
    "crop_intrinsics",
    "flip_intrinsics",
    "flow_from_depth_pose",
    "geometric_consistency",
    "make_intrinsics",
    "matrix_to_axis_angle",
    "matrix_to_pose",
    "matrix_to_quaternion",
    "pixel_grid",
    "pose_to_matrix",
    "project",
    "quaternion_to_axis_angle",
    "resize_intrinsics",
    "rigid_warp",
    "sample_bilinear",
    "skew",
    "transform_points",
    "window_geometric_consistency",
]
