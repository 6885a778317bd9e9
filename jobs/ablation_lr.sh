#!/usr/bin/env bash
# Learning-rate x pose-scale sweep of the main job (street world, warp-out guard on): where does self-supervised
# depth learn fastest within the step budget, and where does it become unstable?
source "$(dirname "$0")/ablation_common.sh"
run_ablation lr schedule.lr=1e-4,3e-4,1e-3 model.pose_scale=0.01,0.1 "$@"
