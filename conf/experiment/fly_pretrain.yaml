# @package _global_
# Pre-training for the closed-loop flight (docs/design.md §15; jobs/fly_study.py): the main job's recipe on
# the flight world itself, the obstacle arena of evdepth-fly, flown at 2-6 m/s (the arena holds a 2 s path up
# to about 6 m/s) with obstacles anywhere in it, as in the fly arena, and references 10 bins apart, where the
# CM loss sees more of the depth than at the main job's base 5 (docs/design.md §13; figures: docs/benchmarks.md §10).
#   evdepth-train experiment=fly_pretrain
defaults:
  - main
  - override /dataset: synthetic_flight

dataset:
  sim:
    forward_speed_min: 2.0
    forward_speed_max: 6.0
    obstacle_distance_max: 30.0
loss:
  base: 10
trainer:
  max_time: "00:00:30:00"
logger:
  experiment_name: fly
  run_name: fly-pretrain
