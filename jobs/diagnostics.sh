#!/usr/bin/env bash
# Diagnostics of the main job (docs/design.md §13): what limits self-supervised depth on the street world?
#   supervised_depth: the same network, data and step budget trained on GT depth (scale-invariant log error):
#                     the ceiling the network reaches in that budget;
#   gt_pose:          the pose head's output replaced by the GT relative poses: only depth is learned from
#                     the CM loss (the gap to the main job is what learning the pose costs).
# Compare their held-out AbsRel ratio (summary.csv) with the main job's at the same ABLATION_STEPS.
source "$(dirname "$0")/ablation_common.sh"
run_ablation diagnostics schedule.variant=self_supervised,supervised_depth,gt_pose "$@"
