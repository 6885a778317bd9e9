# @package _global_
# The goal study of issues 15 and 29 (docs/design.md §15): the four modes and the straight reference (a
# constant depth: what a network without depth flies), 20 paired flights of 30 s each per mode at 128x160 with
# the kernel backend, in the default flight arena (14 x 10 m); pt and pt_ol fly `ckpt` (required).
#   python jobs/fly_study.py                       # pre-trains first, then runs this
#   evdepth-fly experiment=fly_study ckpt=outputs/.../checkpoints/last.ckpt
modes: [gt, pt, pt_ol, tfs, straight]
flights: 20
duration: 30.0
threads: 2
record:
  flights: 1
plots:
  top_views: 2
logger:
  run_name: fly_study
