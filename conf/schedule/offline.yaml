# Offline schedule (docs/design.md §7): dataset epochs, lockstep batches, one TBPTT step per loss window.
kind: offline
lr: 1.0e-4              # Adam learning rate
grad_clip: 1.0          # gradient-norm clip per learning step (null: none)
geo_weight: 0.05        # λ of L_CM + λ·L_geo
window: ${backend.window} # T, bins per loss window (the backend group's, as evdepth-eval's)
base: ${backend.base}   # half-width of the CM references (bins)
