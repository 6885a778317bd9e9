# Domain variant: the forest drone flight of synthetic_drone with blob textures instead of fractal noise
# (domain B of the transfer study: same geometry and motion statistics, other appearance).
defaults:
  - synthetic_drone
  - _self_

name: synthetic_forest_drone_blobs
sim:
  scene: forest_blobs
  edge_width: 0.05    # m
