# evdepth-bench: the CM speed study of the paper's Figure 2, plus the whole-pipeline view of one online
# learning step. Writes speed_study.csv, speed_study.png, pipeline.png into the Hydra run dir and logs them
# (and the resolved config) to MLflow.
#   evdepth-bench                                                      # the full study (CPU; CUDA if present)
#   evdepth-bench bench.backend=[batched,kernel] bench.events_per_bin=[1000,10000]
#   evdepth-bench -m bench.backend=batched,kernel   # one job per backend, then their comparison (sweep dir)
defaults:
  - loss: default        # the learning step's loss (window, base, λ_geo, motion) and the CM study's motion model
  - schedule: online     # the learning step's optimiser (lr, grad_clip, fused_adam): the online schedule's
  - _self_

bench:
  # --- the CM-op grid: backend x events per bin x device; every phase of a case is one CSV row.
  backend: [naive, batched, kernel]
  events_per_bin: [1, 10, 100, 1000, 10000, 100000, 1000000]   # event slots per bin, padding included
  device: [cpu, cuda]                # cuda cases are skipped (and listed) where no GPU is usable
  # The paper's protocol: B = 1, T = 10, 128x128, base = T (null), 10% of each bin padding.
  batch_size: 1
  num_bins: 10
  height: 128
  width: 128
  base: null                         # contribution half-width in bins; null = num_bins
  # Share of each bin's slots that are padding events, placed at (-1, -1) outside the image: the batched
  # backend warps and splats them like real events, the kernel skips them (docs/design.md §3.1).
  padding_fraction: 0.1
  max_flow: 2.0                      # random smooth flows, uniform in [-max_flow, max_flow] px/bin
  flow_grid: 4                       # side of the coarse grid the flows are upsampled from
  seed: 0
  motion: ${loss.motion}             # iterative (docs/design.md §3) or linear
  # Largest events per bin a backend runs at, per device. naive: ~1 s per forward + backward at 10 events
  # per bin on one core, ~11 s at 100, ~2 min and several GiB at 1000 (its cost is linear in the events);
  # batched: several GiB of RAM at 100k.
  max_events_per_bin:
    cpu: {naive: 1000, batched: 100000, kernel: 1000000}
    cuda: {naive: 10, batched: 1000000, kernel: 1000000}
  # CPU threads (torch.set_num_threads) for every case; null = all CPUs of this process.
  threads: null
  # Each CPU case in a fresh process (honest RSS-based memory); CUDA cases in this process.
  isolate_cpu: true
  isolate_cuda: false
  case_timeout_s: 3600
  timing:
    warmup: 1                        # untimed calls per phase
    repeats: 10                      # at most this many timed calls ...
    min_repeats: 3                   # ... at least this many ...
    budget_s: 20.0                   # ... stopping once the timed calls of a phase took this long
  # Per-backend changes of `timing`: the naive backend's calls take minutes at its largest sizes, and it
  # has nothing to warm up (no JIT, no thread pool), so it is timed without warm-up, from one call on.
  backend_timing:
    naive: {warmup: 0, min_repeats: 1}
  # --- one online learning step (docs/design.md §7, §12): T network forwards, flows, CM + geometric loss,
  # backward, Adam, split by phase.
  pipeline:
    enabled: true
    backend: [batched, kernel]
    events_per_bin: [10000]
    device: [cpu, cuda]
    batch_size: 1
    num_bins: ${loss.window}         # T, bins per learning step
    height: 128
    width: 160
    base: ${loss.base}               # the training base (docs/design.md §4)
    padding_fraction: 0.0            # a stream has no padding events
    lr: ${schedule.lr}               # the online schedule's learning rate
    fused_adam: ${schedule.fused_adam}   # the schedules' Adam implementation
    grad_clip: ${schedule.grad_clip}
    geo_weight: ${loss.geo_weight}   # λ of L_CM + λ·L_geo
    geo_direction: ${loss.geo_direction}
    focal_px: null                   # null = 0.75 * width (the timing does not depend on it)
    seed: 0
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
