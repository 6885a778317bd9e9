# @package _global_
# fly_pretrain in a world other than the test arena (issue 29 item 2): the hall of
# conf/dataset/synthetic_flight_hall.yaml (other room, textures, obstacles; forward flight at 2-6 m/s).
#   evdepth-train experiment=fly_pretrain_hall
#   python jobs/fly_study.py --pretrain fly_pretrain_hall
defaults:
  - fly_pretrain
  - override /dataset: synthetic_flight_hall

logger:
  run_name: fly-pretrain-hall
