#!/usr/bin/env bash
# Linear vs iterative warping: flow of the event's own bin only vs warping through every flow map (docs/design.md §3).
source "$(dirname "$0")/ablation_common.sh"
run_ablation motion loss.motion=linear,iterative "$@"
