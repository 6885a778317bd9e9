# Online schedule (docs/design.md §7): one continuous stream, batch 1, a learning step every `window` bins.
# A killed run resumes from its last checkpoint, at the next window of the stream, into the same MLflow run:
#   evdepth-train schedule=online <the same overrides> resume=<its run dir>
kind: online
lr: 1.0e-5
grad_clip: 1.0
geo_weight: 0.05
fused_adam: true        # Adam's fused kernel (same update up to float rounding, docs/design.md §12; false: default)
window: ${backend.window}
base: ${backend.base}   # half-width of the CM references (bins), the backend group's
guard:                  # warp-out guard (docs/design.md §4.1), with the model's min_depth floor
  weight: 1.0           # μ of the motion-bound penalty (0: the paper's loss, docs/design.md §4)
  max_rotation: 0.1     # rad per bin (5 rad/s at 20 ms bins)
  max_translation: 0.25 # share of each pixel's depth per bin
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
