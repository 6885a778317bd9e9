# evdepth-bench: the CM speed study of the paper's Figure 2, plus the whole-pipeline view of one online
# learning step. Writes speed_study.csv, speed_study.png, pipeline.png into the Hydra run dir and logs them
# (and the resolved config) to MLflow.
#   evdepth-bench                                                      # the full study (CPU; CUDA if present)
#   evdepth-bench bench.backend=[batched,kernel] bench.events_per_bin=[1000,10000]
#   evdepth-bench -m bench.backend=batched,kernel   # one job per backend, then their comparison (sweep dir)
defaults:
  - loss: default        # the learning step's loss (window, base, λ_geo, motion) and the CM study's motion model
  - schedule: online     # the learning step's optimiser (lr, grad_clip, fused_adam): the online schedule's
  - bench: default       # evdepth.bench.study_config.StudyConfig (conf/__init__.py): every bench.* default
  - _self_

# The study's settings, their meaning and their defaults are StudyConfig's (CMStudyConfig: the CM-op grid of
# backend x events per bin x device, the paper's protocol B = 1, T = 10, 128x128, base = T, 10 % padding;
# PipelineConfig: one online learning step, docs/design.md §7; TimingPolicy: bench.timing); all of them:
# `evdepth-bench --cfg job --package bench`. Here: what this app changes, and the references to the groups.
bench:
  motion: ${loss.motion}             # iterative (docs/design.md §3) or linear
  timing:
    budget_s: 20.0                   # stop timing a phase once its timed calls took this long
  # Per-backend changes of `timing`: the naive backend's calls take minutes at its largest sizes, and it
  # has nothing to warm up (no JIT, no thread pool), so it is timed without warm-up, from one call on.
  backend_timing:
    naive: {warmup: 0, min_repeats: 1}
  # --- one online learning step (docs/design.md §7, §12): T network forwards, flows, CM + geometric loss,
  # backward, Adam, split by phase; its loss and optimiser are training's.
  pipeline:
    num_bins: ${loss.window}         # T, bins per learning step
    base: ${loss.base}               # the training base (docs/design.md §4)
    lr: ${schedule.lr}               # the online schedule's learning rate
    fused_adam: ${schedule.fused_adam}   # the schedules' Adam implementation
    grad_clip: ${schedule.grad_clip}
    geo_weight: ${loss.geo_weight}   # λ of L_CM + λ·L_geo
    geo_direction: ${loss.geo_direction}
    motion: ${loss.motion}

# CSV files of earlier runs (same schema, e.g. from jobs/gpu_speed_study.py) merged into this run's table
# and figures; with bench.backend=[] and bench.pipeline.enabled=false nothing new is measured.
extra_csv: []

figure:
  # Bin duration for which the dataset bands are drawn, and the bands as typical event rates of the whole
  # sensor. APPROXIMATE values, not measured here: both datasets were recorded with 346x260 DAVIS sensors;
  # MVSEC (Zhu et al., RA-L 2018; driving and drone sequences, e.g. outdoor_day, indoor_flying) typically
  # runs at ~1e5 to 5e5 events/s, UZH-FPV (Delmerico et al., ICRA 2019; aggressive drone racing flights)
  # at ~5e5 to 3e6 events/s. At 20 ms bins: MVSEC ~2k-10k, UZH-FPV ~10k-60k events per bin.
  bin_duration_s: 0.02
  dataset_bands:
    - {name: MVSEC, low_events_per_s: 1.0e5, high_events_per_s: 5.0e5}
    - {name: UZH-FPV, low_events_per_s: 5.0e5, high_events_per_s: 3.0e6}
  dpi: 130

mlflow:
  enabled: true
  experiment: speed_study
  # null: $MLFLOW_TRACKING_URI, else the embedded SQLite store ./mlruns/mlflow.db (see evdepth.tracking).
  tracking_uri: null
  run_name: null                     # null: "<backends> <devices>"

hydra:
  callbacks:
    # -m sweeps: the jobs' CSVs merged into one comparison in the sweep folder (evdepth.apps.bench).
    sweep_comparison:
      _target_: evdepth.apps.bench.SweepComparison
