# Pre-training world for the closed-loop flight that is not its test arena (issue 29 item 2; the paper
# pre-trains on UZH-FPV and flies in its own arena): a larger, taller hall (20 x 12 x 5 m) with blob
# textures (the arena: fractal noise), denser and other-sized obstacles (8 boxes, 8 panels, 16 thin poles),
# flown forward at 2-6 m/s with smooth yaw (the arena is flown at 0.5 m/s).
#   evdepth-train experiment=fly_pretrain dataset=synthetic_flight_hall
defaults:
  - synthetic_flight
  - _self_

name: synthetic_flight_hall
sim:
  scene: flight_blobs
  edge_width: 0.05           # m
  room_length: 20.0          # m
  room_width: 12.0           # m
  room_height: 5.0           # m
  n_boxes: 8
  box_size_min: 0.3          # m
  box_size_max: 1.6
  flight_panels: 8
  n_poles: 16
  pole_radius_min: 0.04      # m
  pole_radius_max: 0.15
  forward_speed_min: 2.0     # m/s
  forward_speed_max: 6.0
  obstacle_distance_max: 30.0
