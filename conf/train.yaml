# evdepth-train: self-supervised training of the recurrent depth / ego-motion network by contrast
# maximization (docs/design.md §4–§7), logged to MLflow.
#   evdepth-train                                   # offline on the default synthetic dataset
#   evdepth-train experiment=smoke                  # a complete run in about a minute on 2 CPU cores
#   evdepth-train experiment=main                   # the main job (train, then evaluate on held-out sequences)
#   evdepth-train schedule=online                   # online learning on a stream
#   evdepth-train -m loss.geo_weight=0,0.05 hydra/launcher=local_joblib   # a sweep (parent + child runs)
#   evdepth-train resume=outputs/<date>/<time>_<id>   # resume a killed run into the same MLflow run
#   evdepth-train schedule=online resume=outputs/<date>/<time>_<id>   # online: the stream goes on at the next window
defaults:
  - dataset: synthetic
  - model: depth_pose_net
  - backend: kernel
  - loss: default
  - schedule: offline
  - trainer: cpu
  - logger: mlflow
  - callbacks: default
  - _self_
  - experiment: null

# Cached datasets live in <cache_root>/<name>-<hash12>/ (relative paths: relative to the launch dir).
cache_root: ${oc.env:EVDEPTH_DATA_DIR,data_cache}
seed: 0
# torch CPU threads (intra-op); null keeps torch's default.
threads: null
# Resume: a run folder (outputs/...), its checkpoints/ folder or a checkpoint file; null starts anew.
# Pass the killed run's schedule and overrides again: every other changed key is an error naming it
# (where things are read and written, logging, checkpoint intervals, evaluation and the step / epoch
# limits may change). Online runs go on at the next window of their stream; pretrain_online keeps its
# finished stages and resumes the one killed.
resume: null
# Keys allowed to differ from the resumed run's config anyway (e.g. [schedule.lr]); recorded in the run's
# tag evdepth.resume_changed (its params keep the values it started with).
resume_allow: []

# Slices and batches of the offline schedule: its datamodule, completed with the dataset, cache_root, loss.window
# and seed by evdepth.train.job_settings.build_datamodule.
data:
  _target_: evdepth.train.training_data.OrderedDataModule
  _partial_: true
  slice_len: 100          # L, bins per training slice (a multiple of loss.window)
  batch_size: 8           # B, slices stepped in lockstep
  eval_batch_size: null   # null: batch_size
  num_workers: 2          # DataLoader worker processes
  generate_workers: 2     # processes generating a dataset that is not cached yet
  augment:                # per-slice augmentation probabilities (docs/design.md §2); null: off
    polarity: 0.5
    left_right: 0.5
    time_reversal: 0.5

# Evaluation on held-out sequences after training (evdepth.eval.evaluate_sequences).
evaluate:
  enabled: true
  split: test             # split of the dataset evaluated
  sequences: null         # how many of its sequences (null: all)
  max_bins: null          # bins per sequence (null: all)
  image_every: 10         # windows between preview images (null: none)
  max_image_windows: 2
  curve:                  # offline: a held-out learning curve during training (heldout_curve.csv / .png)
    every: null           # learning steps between its points (null: no curve)
    split: val
    sequences: 1
    max_bins: null        # bins per sequence (null: all)

hydra:
  # One folder per run: two runs started in the same second differ by the random suffix.
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${evdepth.run_suffix:}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}_${evdepth.run_suffix:}
  job:
    chdir: false
  callbacks:
    output_dir:
      _target_: evdepth.apps.cli.OutputDirCheck
    mlflow_parent:
      _target_: evdepth.tracking.sweep.ParentRunCallback
  help:
    app_name: evdepth-train
    header: |
      evdepth-train: self-supervised depth / ego-motion learning from events by contrast maximization.
      Pick one option per group (e.g. schedule=online backend=batched experiment=smoke) and override
      any key (e.g. schedule.lr=3e-5 trainer.max_steps=100). Runs are logged to MLflow
      (default: sqlite store in ./mlruns, MLFLOW_TRACKING_URI overrides).
