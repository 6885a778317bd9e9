# Online schedule (docs/design.md §7): one continuous stream, batch 1, a learning step every loss.window bins.
# A killed run resumes from its last checkpoint, at the next window of the stream, into the same MLflow run:
#   evdepth-train schedule=online <the same overrides> resume=<its run dir>
kind: online
module:                 # its Lightning module, built with the network, the CM backend and the learning settings
  _target_: evdepth.train.online.OnlineSchedule
  _partial_: true
  log_every: ${..log_every}
lr: 1.0e-5              # Adam learning rate
grad_clip: 1.0          # gradient-norm clip per learning step (null: none)
fused_adam: true        # Adam's fused kernel (same update up to float rounding, docs/design.md §12; false: default)
learn: true             # false: frozen network (forward and loss only; the PT baseline)
init_checkpoint: null   # start from this checkpoint's network (null: from scratch)
log_every: 10           # windows per logged metric point (means over them)
stream:                 # the stream: sequences of `dataset` played one after another
  split: train
  sequences: 10         # how many sequences of the split (null: all)
  passes: 1             # times the list is played
  max_windows: null     # stop after this many windows (null: the whole stream)
heldout:                # checkpoints every `every` windows, evaluated on held-out sequences
  split: test
  sequences: 1
  max_bins: 100
  every: 50             # K: windows between checkpoints / evaluations (the points a killed run resumes from)
