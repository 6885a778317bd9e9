#!/usr/bin/env bash
# λ_geo ablation: weight of the geometric consistency term in L_CM + λ·L_geo (paper: 0.05).
source "$(dirname "$0")/ablation_common.sh"
run_ablation geo loss.geo_weight=0,0.01,0.05,0.2 "$@"
