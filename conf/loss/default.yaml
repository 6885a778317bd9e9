# The CM loss (docs/design.md §4): one home for the settings that training (every schedule and its held-out
# evaluation), evdepth-eval, evdepth-infer, evdepth-fly's online learning and evdepth-bench's learning step read.
# L = L_CM + geo_weight·L_geo + guard.weight·L_guard over windows of `window` bins.
window: 10              # T, bins per loss window (one learning step per window)
base: 5                 # half-width in bins of the CM references an event contributes to
geo_weight: 0.05        # λ of L_CM + λ·L_geo
# Which depth map of a consecutive pair L_geo projects into the other's view: earlier_to_later (the paper's
# D_{0→1}, with the inverse of the bin's pose) or later_to_earlier (this project's first choice, the bin's pose).
geo_direction: later_to_earlier
# Motion model of the CM warp: iterative (warp through every flow map, docs/design.md §3) or linear (flow of the
# event's own bin); every backend takes it.
motion: iterative
guard:                  # warp-out guard (docs/design.md §4.1), with the model's min_depth floor
  weight: 1.0           # μ of the motion-bound penalty (0: the paper's loss, docs/design.md §4)
  max_rotation: 0.1     # rad per bin (5 rad/s at 20 ms bins)
  max_translation: 0.25 # share of each pixel's depth per bin
