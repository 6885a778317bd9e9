# Domain variant: drone-like forward flight at constant height through a forest of textured poles.
defaults:
  - synthetic
  - _self_

name: synthetic_forest_drone
sim:
  scene: forest_noise
  motion: drone
  room_length: 12.0   # m
  room_width: 10.0    # m
  room_height: 4.0    # m
  drone_speed: 3.0    # m/s
  drone_height: 1.5   # m
