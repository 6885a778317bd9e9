# The default dataset: the built-in synthetic event world (evdepth.sim), room with noise textures.
# Read by the evdepth-data app; `sim:` is evdepth.sim.config.SimConfig, a structured config (conf/__init__.py):
# its fields, units and defaults are written there once; dataset.sim.<field>=<value> overrides one.
defaults:
  - sim: default        # dataset/sim/default: SimConfig
  - _self_

kind: synthetic
name: synthetic_room_noise
height: 128
width: 160
bin_duration: 0.02     # s
bin_cap: null          # max events per bin (null = no cap)
min_events_per_bin: 10
sequence_duration: 2.0 # s
splits: {train: 200, val: 10, test: 10}   # number of sequences per split
seed: 0
