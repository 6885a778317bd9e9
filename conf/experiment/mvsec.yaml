# @package _global_
# The paper's MVSEC recipe (Table 1; docs/paper-protocol.md): offline training on outdoor_day2 (45-650 s)
# with 20 ms bins, batch 8, evaluation on outdoor_day1 and outdoor_night1 (Table 1 per sequence: MAE at
# 10 / 20 / 30 m masked by events, and dense; per-frame median scaling).
#   evdepth-data dataset=mvsec dataset.root=<folder>            # convert once into the cache (optional)
#   evdepth-train experiment=mvsec data_root=<folder>           # convert if needed, train, evaluate
# Binning, crop (192 x 344), splits and spans come from conf/dataset/mvsec.yaml; this file holds the training
# protocol. Polarity and left-right flips; no time reversal (the paper uses it only for DSEC).
defaults:
  - override /dataset: mvsec
  - override /backend: kernel

# Required, data_root=<folder>: the folder with the MVSEC files (layout: conf/dataset/mvsec.yaml).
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
  split: test             # outdoor_day1, outdoor_night1: Table 1 in eval.json and MLflow
  image_every: 100
logger:
  run_name: mvsec
