# @package _global_
# The main job: offline training on the synthetic street world (128x160, 20 ms bins, 2 s sequences of a
# car driving at 5-15 m/s: the world where the CM loss sees depth, docs/design.md §13) with the kernel
# backend on 2 CPU cores for a fixed wall-clock budget, then evaluation on held-out street sequences:
# median-scaled depth AbsRel and MAE vs the constant-depth prediction (eval.json, MLflow).
#   evdepth-train experiment=main
# The dataset (20 sequences) is generated on the first run and cached (a few minutes on 2 cores).
defaults:
  - override /dataset: synthetic_street
  - override /backend: kernel

dataset:
  splits: {train: 16, val: 1, test: 3}
data:
  slice_len: 50           # 5 loss windows per slice: more, shorter slices per epoch
  batch_size: 2           # more learning steps within the budget
  num_workers: 1
schedule:
  lr: 3.0e-4              # above the paper's 1e-4: the budget is minutes, not 50 epochs
trainer:
  max_epochs: 1000
  max_time: "00:00:11:00" # training budget; generation and evaluation come on top
  check_val_every_n_epoch: 10
  limit_val_batches: 1
  log_every_n_steps: 5
  enable_progress_bar: true
callbacks:
  checkpoint:
    every_n_train_steps: 100
evaluate:
  split: test
  sequences: 3
  curve: {every: 100}     # the learning curve: held-out AbsRel ratio to constant depth vs learning steps
threads: 2
logger:
  run_name: main
