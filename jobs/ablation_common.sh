# Shared by the ablation recipes (sourced): one Hydra multirun per sweep, 2 parallel joblib jobs with one
# torch thread each, one MLflow parent run per sweep (a child run per point), then a summary CSV of the
# children (swept params, held-out figures, wall time) and a CSV of their train/loss history.
#   ABLATION_STEPS (default 600): learning steps per point of a main-job sweep (a step budget, so points
#     compare at equal training whatever the load of the machine; wall time is reported alongside);
#   ABLATION_MINUTES (default 20): wall-clock guard per point; EVDEPTH_TRAIN (default: evdepth-train on PATH,
#     else .venv/bin/evdepth-train, as jobs/find_tools.sh finds it).
# train/loss is logged after every batch (trainer.log_every_n_steps=1), so that train_loss.csv has a point
# per batch (the mean of its loss windows) and a short sweep has points too.
set -euo pipefail
steps="${ABLATION_STEPS:-600}"
minutes="${ABLATION_MINUTES:-20}"
jobs_dir="$(dirname "${BASH_SOURCE[0]}")"
source "$jobs_dir/find_tools.sh"
train="${EVDEPTH_TRAIN:-$(evdepth_tool evdepth-train)}"
python="$(evdepth_tool python)"
run_sweep() {  # run_sweep <name> <overrides...>: any multirun, summarised
  local name="$1"; shift
  local sweep_dir="multirun/ablation_${name}/$(date +%Y-%m-%d_%H-%M-%S)"
  "$train" -m hydra/launcher=local_joblib threads=1 "hydra.sweep.dir=$sweep_dir" \
    "logger.experiment_name=ablation_${name}" trainer.log_every_n_steps=1 "$@"
  "$python" "$jobs_dir/ablation_summary.py" "$sweep_dir" --out "$sweep_dir/summary.csv" \
    --history "$sweep_dir/train_loss.csv"
}
run_ablation() {  # run_ablation <name> <sweep overrides...>: the main job per point, with a step budget
  local name="$1"; shift
  run_sweep "$name" experiment=main "trainer.max_steps=$steps" \
    "trainer.max_time=00:00:$(printf '%02d' "$minutes"):00" "$@"
}
