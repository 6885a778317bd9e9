"""The recurrent depth and ego-motion network (docs/design.md §6)."""

from evdepth.model.convgru import ConvGRUCell
from evdepth.model.depth_pose_net import DepthPoseNet

__all__ = ["ConvGRUCell", "DepthPoseNet"]
