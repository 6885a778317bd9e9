#!/usr/bin/env bash
# T / base ablation: loss window length T (bins per learning step) and the CM reference half-width base.
# Slices of 60 bins are a multiple of every T here.
source "$(dirname "$0")/ablation_common.sh"
run_ablation window data.slice_len=60 loss.window=5,10,20 loss.base=2,5 "$@"
