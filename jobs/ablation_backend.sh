#!/usr/bin/env bash
# Backend ablation: the CM backends share one semantics (docs/design.md §3), so the same training gives the same
# losses up to float rounding, at different speeds.
#   1. naive vs batched vs kernel on a tiny config (the smoke job with bins capped at 30 events, float64
#      rounding apart identical losses step by step: compare train_loss.csv of that sweep);
#   2. batched vs kernel on the main job with a step budget (held-out figures agree; wall time differs).
source "$(dirname "$0")/ablation_common.sh"
run_sweep backend_tiny experiment=smoke dataset.name=smoke_cap30 dataset.bin_cap=30 trainer.max_steps=4 \
  evaluate.max_bins=20 backend=naive,batched,kernel "$@"
run_ablation backend backend=batched,kernel "$@"
