# Domain variant: a drone flying forward at constant height with smooth yaw through a flight arena of
# textured boxes, panels and poles (the paper's flight arena, UZH-FPV-like). Obstacles stand between
# obstacle_clearance and obstacle_distance_max from the path, which is drawn first. The CM loss sees
# little depth here (jobs/depth_observability.py: depth share about 5 % at base 5, 16 % at base 10):
# at <= 3 m/s a half-window of 0.1 s moves the camera <= 0.3 m against obstacles 2-8 m away.
defaults:
  - synthetic
  - _self_

name: synthetic_flight_noise
sim:
  scene: flight_noise
  motion: forward
  room_length: 14.0          # m, the arena
  room_width: 10.0           # m
  room_height: 4.0           # m
  n_boxes: 10
  flight_panels: 6
  n_poles: 12
  obstacle_clearance: 0.5    # m; obstacle_distance_max and the forward_* path: SimConfig's defaults
