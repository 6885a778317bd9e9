# Offline schedule (docs/design.md §7): dataset epochs, lockstep batches, one TBPTT step per loss window.
kind: offline
lr: 1.0e-4              # Adam learning rate
grad_clip: 1.0          # gradient-norm clip per learning step (null: none)
geo_weight: 0.05        # λ of L_CM + λ·L_geo
# Which depth map of a consecutive pair L_geo projects into the other's view: earlier_to_later (the paper's
# D_{0→1}, with the inverse of the bin's pose) or later_to_earlier (this project's first choice, the bin's pose).
geo_direction: later_to_earlier
window: ${backend.window} # T, bins per loss window (the backend group's, as evdepth-eval's)
base: ${backend.base}   # half-width of the CM references (bins), the backend group's
variant: self_supervised # what depth is learned from; diagnostics: supervised_depth (the GT ceiling), gt_pose
fused_adam: true        # Adam's fused kernel (same update up to float rounding, docs/design.md §12; false: default)
guard:                  # warp-out guard (docs/design.md §4.1), with the model's min_depth floor
  weight: 1.0           # μ of the motion-bound penalty (0: the paper's loss, docs/design.md §4)
  max_rotation: 0.1     # rad per bin (5 rad/s at 20 ms bins)
  max_translation: 0.25 # share of each pixel's depth per bin
