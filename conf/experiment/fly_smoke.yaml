# @package _global_
# A complete tiny closed-loop study in a few minutes on 2 CPU cores: all five modes, 2 flights of 4 s each at
# 64x80 in a small arena; without ckpt= the modes pt and pt_ol fly a random network (allow_random_checkpoint:
# the smoke run checks the plumbing, not the behaviour).
#   evdepth-fly experiment=fly_smoke
defaults:
  - override /backend: batched

flights: 2
allow_random_checkpoint: true
duration: 4.0
dataset:
  name: fly_smoke
  height: 64
  width: 80
  sim:
    room_length: 8.0
    room_width: 6.0
    n_boxes: 3
    n_poles: 3
    texture_size: 256
arena:
  obstacle_gap: 0.5     # m: the small arena holds 6 obstacles this far apart
perception:
  calibration:
    duration: 1.0
record:
  flights: 1
plots:
  top_views: 1
logger:
  run_name: fly_smoke
