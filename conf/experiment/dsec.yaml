# @package _global_
# The paper's DSEC recipe (Table 2; docs/paper-protocol.md): offline training on the daylight training
# sequences (interlaken_00_*, zurich_city_{04,05,06,07,08,11}_*), thun_00_a for validation, batch 4, 10 ms
# bins capped at 100k events in training (conf/dataset/dsec.yaml), with time reversal as well as polarity
# and left-right flips.
#   evdepth-data dataset=dsec dataset.root=<folder>             # convert once into the cache (optional)
#   evdepth-train experiment=dsec data_root=<folder>            # convert if needed, train, evaluate (thun_00_a)
# Table 2 then comes from evdepth-eval (the test split has no public GT):
#   evdepth-eval ckpt=<run>/checkpoints/last.ckpt dataset=dsec dataset.root=<folder> split=train
#     -> prints disp_ratio_estimate, the "approx." ratio; scored with disparity.approx_ratio=<value> on
#        split=val (thun_00_a, with GT), or written as the benchmark submission:
#   evdepth-eval ... split=test disparity.approx_ratio=<value> submission.dir=<out> \
#     submission.timestamps=<folder of test_disparity_timestamps/*.csv>
defaults:
  - override /dataset: dsec
  - override /backend: kernel

# Required, data_root=<folder>: the folder holding DSEC's train/ and test/ (layout: conf/dataset/dsec.yaml).
data_root: null
dataset:
  root: ${data_root}
data:
  slice_len: 100          # L, bins per training slice (docs/design.md §7)
  batch_size: 4           # B: the paper lowers it to 4 for DSEC
  augment:
    polarity: 0.5
    left_right: 0.5
    time_reversal: 0.5    # only DSEC uses time reversal in the paper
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
  split: val              # thun_00_a (disparity GT): depth and per-frame median disparity figures in eval.json
  image_every: 100        # and MLflow; Table 2 (best, approx., per-city) and the submission: evdepth-eval (above)
logger:
  run_name: dsec
