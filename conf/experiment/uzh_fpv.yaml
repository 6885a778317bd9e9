# @package _global_
# The paper's UZH-FPV recipe (docs/paper-protocol.md): offline training on the indoor forward-facing flights
# indoor_forward_{3,5,6,7,9}_davis_with_gt and indoor_forward_{8,11,12}_davis (128 x 160 after the authors'
# raw crop and every-second-pixel subsampling, 10 ms bins from 30 s after the first event:
# conf/dataset/uzh_fpv.yaml), batch 8, evaluated on indoor_forward_10_davis_with_gt (dataset.sequences.val).
#   evdepth-data dataset=uzh_fpv dataset.root=<folder>          # convert once into the cache (optional)
#   evdepth-train experiment=uzh_fpv data_root=<folder>         # convert if needed, train, evaluate
# Polarity and left-right flips; no time reversal (the paper uses it only for DSEC).
defaults:
  - override /dataset: uzh_fpv
  - override /backend: kernel

# Required, data_root=<folder>: the folder with the flights and calibration (layout: conf/dataset/uzh_fpv.yaml).
data_root: null
dataset:
  root: ${data_root}
data:
  slice_len: 100          # L, bins per training slice (docs/design.md §7)
  batch_size: 8           # B, slices stepped in lockstep
  augment:
    polarity: 0.5
    left_right: 0.5
    time_reversal: 0.0
# The paper's loss, L_CM + 0.05 L_geo (loss.geo_weight): this project's warp-out guard and depth floor
# (docs/design.md §4.1) are off; it collapsed only at lr 1e-2, not at 1e-3..3e-3 nor at the paper's 1e-4
# (docs/paper-protocol.md). Switch them on with loss.guard.weight=1.0 model.min_depth=0.1.
model:
  min_depth: 0.0
schedule:
  lr: 1.0e-4              # Adam, constant (paper §4.1 "Setup", supplement "Training")
loss:
  geo_weight: 0.05        # λ (supplement, "Training")
  geo_direction: earlier_to_later   # the paper's D_{0→1} (docs/paper-protocol.md, L_geo rows)
  guard:
    weight: 0.0           # μ: off (the paper's loss)
trainer:
  max_epochs: 50          # the paper's 50 epochs
evaluate:
  split: val              # the held-out flight: depth figures and RSAT in eval.json and MLflow
  curve: {every: 1000, split: val, sequences: 1}   # held-out learning curve (AbsRel ratio, MAE, RSAT)
logger:
  run_name: uzh_fpv
