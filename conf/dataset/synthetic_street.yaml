# Domain variant: a car driving along a street of buildings, parked cars, lamp posts and trees
# (MVSEC-like outdoor driving). The room is the street: 120 m long along world x, its side walls the
# next row of buildings, its ceiling an untextured sky. The CM loss sees depth well here
# (jobs/depth_observability.py: depth share about 58 % at base 5, 68 % at base 10).
defaults:
  - synthetic
  - _self_

name: synthetic_street_noise
sim:
  scene: street_noise
  motion: forward
  room_length: 120.0         # m, along the street
  room_width: 40.0           # m
  room_height: 25.0          # m, the sky
  obstacle_clearance: 1.0    # m; the street's and lane's widths: SimConfig's defaults
  forward_speed_min: 5.0     # m/s, drawn per sequence
  forward_speed_max: 15.0    # m/s
  forward_height: 1.4        # m, a camera behind the windscreen
  forward_yaw_rate_max: 0.1  # rad/s, gentle turns
  forward_lateral_max: 0.5   # m, within the lane
  forward_bank_gain: 0.0     # a car does not bank
