# Domain variant: the street of synthetic_street with blob textures instead of fractal noise
# (same geometry and motion statistics, other appearance).
defaults:
  - synthetic_street
  - _self_

name: synthetic_street_blobs
sim:
  scene: street_blobs
  edge_width: 0.05    # m
