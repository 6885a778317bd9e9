# Domain variant: the flight arena of synthetic_flight with blob textures instead of fractal noise
# (same geometry and motion statistics, other appearance).
defaults:
  - synthetic_flight
  - _self_

name: synthetic_flight_blobs
sim:
  scene: flight_blobs
  edge_width: 0.05    # m
