# Lightning Trainer on CPU (one process). Any lightning.Trainer argument may be added here (+trainer.<key>=...;
# a key that is not one is an error naming it). Partial: evdepth-train adds its logger, callbacks, checkpoint
# plugin and run dir, and the online stage fixes its own limits (evdepth.train.job_settings.build_trainer).
_target_: lightning.Trainer
_partial_: true
accelerator: cpu
devices: 1
strategy: auto
max_epochs: 50          # docs/design.md §7 paper scale
max_steps: -1           # learning steps (= loss windows); -1: no limit
max_time: null          # wall-clock limit "DD:HH:MM:SS" (null: none)
limit_train_batches: null
limit_val_batches: null
val_check_interval: null
check_val_every_n_epoch: 1
num_sanity_val_steps: 0
log_every_n_steps: 10
enable_progress_bar: true
enable_model_summary: true
precision: 32-true
deterministic: false
