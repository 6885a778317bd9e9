"""The one declaration of the ground-truth fields, shared by Sequence, Clip and ClipBatch."""

from __future__ import annotations

import numpy as np

from evdepth.data.datamodule import ClipBatch
from evdepth.events.clip import Clip
from evdepth.events.sequence import CLIP_GT_FIELDS, GT_FIELDS, GT_SPECS, Sequence, gt_names, gt_values
from evdepth.events.types import BinIndex, Events


def test_every_container_carries_the_declared_fields():
    assert CLIP_GT_FIELDS == ("depth", "rel_pose", "flow", "flow_bwd")
    assert GT_FIELDS == (*CLIP_GT_FIELDS, "cam_pose")
    assert gt_names(Sequence) == GT_FIELDS
    assert gt_names(Clip) == gt_names(ClipBatch) == CLIP_GT_FIELDS


def test_spec_shapes_and_slices():
    n, H, W = 7, 4, 5
    assert GT_SPECS["depth"].shape(n, H, W) == (8, 4, 5)
    assert GT_SPECS["rel_pose"].shape(n, H, W) == (7, 6)
    assert GT_SPECS["flow"].shape(n, H, W) == (7, 2, 4, 5)
    assert GT_SPECS["cam_pose"].shape(n, H, W) == (8, 4, 4)
    assert [s.name for s in GT_SPECS.values() if s.is_map] == ["depth", "flow", "flow_bwd"]
    assert GT_SPECS["depth"].stop(3) == 4 and GT_SPECS["flow"].stop(3) == 3


def test_gt_values_lists_only_what_is_set():
    events = Events(np.array([0.0, 0.01]), np.zeros(2), np.zeros(2), np.ones(2))
    seq = Sequence(events, BinIndex([0, 2], [0.0, 0.01]), np.eye(3), 1, 1, depth=np.ones((2, 1, 1)))
    assert list(gt_values(seq)) == ["depth"]
    clip = Clip(
        events=[events],
        frames=np.zeros((1, 2, 1, 1)),
        K=np.eye(3),
        height=1,
        width=1,
        rel_pose=np.zeros((1, 6)),
    )
    assert list(gt_values(clip)) == ["rel_pose"] and clip.rel_pose.dtype == GT_SPECS["rel_pose"].dtype
