#!/usr/bin/env bash
# The paper's Figure 2 speed study on this machine, as one evdepth-bench run (one MLflow run):
#   CM op: backends naive (<= 1000 events/bin), batched (<= 100k), kernel (<= 1M) x events per bin
#   1, 10, ..., 1M x CPU (and CUDA where torch sees a GPU) x phases warp, splat, warp+splat, backward, total;
#   protocol B = 1, T = 10, 128x128, base = T, 10% of every bin padding events outside the image;
#   plus one online learning step (10 bins, 128x160, batch 1) split by phase, for batched and kernel.
# Outputs in outputs/speed_study/<UTC time>/: speed_study.csv, speed_study.png, pipeline.png, ratios.txt
# (and the same logged to MLflow: ./mlruns/mlflow.db unless MLFLOW_TRACKING_URI is set).
#
#   jobs/speed_study.sh                              # the full study (~15-20 min on 2 cores)
#   jobs/speed_study.sh bench.threads=1              # any Hydra override of conf/bench.yaml
#   EVDEPTH_KERNEL_CFLAGS="-mavx2 -mfma" jobs/speed_study.sh   # the AVX2 build (CSV column kernel_isa, titles)
# A GPU box without hydra/mlflow: `python jobs/gpu_speed_study.py --out gpu.csv` there, then here
#   jobs/speed_study.sh bench.backend=[] bench.pipeline.enabled=false 'extra_csv=[/abs/gpu.csv,/abs/cpu.csv]'
# draws the combined figure without measuring anything.
set -euo pipefail
cd "$(dirname "$0")/.."
source jobs/find_tools.sh
bench="$(evdepth_tool evdepth-bench)"
echo "load before the study: $(uptime)"
"$bench" hydra.run.dir="outputs/speed_study/$(date -u +%Y%m%d-%H%M%S)" "$@"
echo "load after the study: $(uptime)"
