# @package _global_
# A complete offline run in about a minute on 2 CPU cores: a tiny synthetic dataset (6 sequences of
# 0.6 s at 64x80, generated once and cached), a few learning steps, validation, checkpoints,
# held-out evaluation, MLflow logging.
#   evdepth-train experiment=smoke
defaults:
  - override /backend: batched
  - override /callbacks: minimal

dataset:
  name: smoke
  height: 64
  width: 80
  sequence_duration: 0.6
  splits: {train: 4, val: 1, test: 1}
data:
  slice_len: 20
  batch_size: 2
  num_workers: 0
  generate_workers: 2
trainer:
  max_epochs: 1
  max_steps: 6
  log_every_n_steps: 1
  enable_progress_bar: false
evaluate:
  max_bins: 40
  image_every: 2
  max_image_windows: 1
loss:
  window: 10
logger:
  run_name: smoke
