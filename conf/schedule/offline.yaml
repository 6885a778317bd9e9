# Offline schedule (docs/design.md §7): dataset epochs, lockstep batches, one TBPTT step per loss window
# (the loss and its window: the `loss` group).
kind: offline
module:                 # its Lightning module, built with the network, the CM backend and the learning settings
  _target_: evdepth.train.offline.OfflineSchedule
  _partial_: true
lr: 1.0e-4              # Adam learning rate
grad_clip: 1.0          # gradient-norm clip per learning step (null: none)
variant: self_supervised # what depth is learned from; diagnostics: supervised_depth (the GT ceiling), gt_pose
fused_adam: true        # Adam's fused kernel (same update up to float rounding, docs/design.md §12; false: default)
