# evdepth-eval: evaluate a trained network on held-out sequences (docs/design.md §8) and print the metrics next to
# the constant-depth / zero-flow baseline; writes eval.json and PNGs into the Hydra run dir and, when the
# checkpoint belongs to an MLflow run, logs them back into that run (metrics eval/*, artifacts eval/).
# A checkpoint of evdepth-train records its run's config: the keys marked [run] below take the run's values
# (its held-out evaluation's dataset, split, sequences and bins, its loss (the window loss.window /
# loss.base, the motion model), its model and backend) unless set on the command line; the printout lists them. A plain
# state dict records nothing: name the data (dataset=<name> or data_path=...).
#   evdepth-eval ckpt=outputs/.../checkpoints/last.ckpt     # what and how the run evaluated
#   evdepth-eval run_id=<mlflow run id>                     # downloads the run's checkpoint artifact
#   evdepth-eval ckpt=last.ckpt backend=kernel max_bins=null # the run's data, another backend, every bin
#   evdepth-eval ckpt=net.pt data_path=/data/seqs backend=batched device=cuda
defaults:
  - dataset: synthetic      # [run]
  - model: depth_pose_net   # [run]
  - backend: kernel         # [run] identical results to naive / batched (docs/design.md §3), much faster
  - loss: default           # [run] the CM loss window (loss.window, loss.base) of CM loss and RSAT, the motion model
  - _self_

ckpt: null            # Lightning checkpoint (net under "net.") or a plain state_dict file
run_id: null          # MLflow run whose checkpoint artifact is evaluated (instead of ckpt)
ckpt_artifact: null   # artifact path of that checkpoint (null: the run's last.ckpt, else its last *.ckpt)
tracking_uri: null    # MLflow store (null: MLFLOW_TRACKING_URI or the project-local default)
log_to_run: true      # log the evaluation into the checkpoint's MLflow run when there is one

# Held-out data: the `split` of the cached `dataset` (generated on first use), unless data_path is given
# (a sequence file, or a folder of *.h5 sequence files). Naming the data (dataset=<name> or data_path=)
# leaves split, max_sequences and max_bins as set here, not the run's.
split: test           # [run] evaluate.split (an online checkpoint: schedule.heldout.split)
data_path: null
cache_root: ${oc.env:EVDEPTH_DATA_DIR,data_cache}
num_workers: 2        # dataset generation processes
max_sequences: null   # [run] evaluate only the first N sequences (evaluate.sequences)
max_bins: null        # [run] and only the first N bins of each (evaluate.max_bins)

device: auto          # auto (cuda if available), cpu, cuda, cuda:1, ...
threads: null         # torch CPU threads (intra-op); null keeps torch's default (on a busy shared CPU, 1 can be
                      # much faster than oversubscribed threads)
cutoffs: [10.0, 20.0, 30.0]   # MAE depth cutoffs [m]
max_depth: null       # GT beyond this depth [m] is ignored by every depth metric
disparity:            # Table 2 (DSEC): score depth as stereo disparity (1PE, 2PE, MAE, RMSE) where f x b is known
  focal_baseline: null   # focal length [px] x stereo baseline [m] (disparity = f b / depth); null: each file's
                         # provenance focal_baseline (the DSEC reader records it), none for other datasets
  scales: [median, best] # per-frame median scale; "best": ONE factor for the whole set, grid-searched (least MAE)
  approx_ratio: null     # "approx." scale (scored whenever set): the disp_ratio_estimate that a run with
                         # split=train prints (median over training frames of the per-frame median scales)
  # Per-city fixed factors {sequence-name prefix: factor} (a Table 2 row; null: none). The authors' evaluation
  # config of their DSEC network: disparity.city_scales='{interlaken: 20.2, thun: 33.9, zurich_city: 28.6}'
  # (factors on 1 / predicted depth, valid for a network of the same output scale).
  city_scales: null
  best_grid:             # scales searched by "best": geomspace(low, high, steps), absolute factors on
    low: 1.0e-2          # 1 / predicted depth (so they include f x b); a best scale at an end is reported
    high: 1.0e+6
    steps: 8001          # step ratio (high / low)^(1 / (steps - 1)): 0.23 % here
submission:           # DSEC disparity benchmark PNGs (uint16, disparity x 256) at the test timestamps
  dir: null              # write <dir>/<sequence>/<file index:06d>.png (needs disparity.approx_ratio); null: none
  timestamps: null       # folder of DSEC's test_disparity_timestamps/<sequence>.csv
  # Which prediction a timestamp takes: bin_end, the end of the bin whose span holds it (the authors'
  # dsec.py; the paper does not say); nearest_edge, the nearest bin edge within `tolerance`.
  timing: bin_end
  tolerance: 0.005       # s, nearest_edge only: the farthest a timestamp may be from its bin edge
  compression: 3         # PNG zlib level 0-9 (lossless at every level)
images:
  every: 10           # pictures of windows k/2, k/2 + k, ... of each sequence, k = every (null: none);
                      # the last complete window of a shorter sequence
  max_windows: 4      # at most this many windows in all
  scale: 2            # PNG enlargement (nearest neighbour)
progress: true

hydra:
  # One folder per evaluation (eval.json, images): two started in the same second differ by the suffix.
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${evdepth.run_suffix:}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}_${evdepth.run_suffix:}
  callbacks:
    output_dir:
      _target_: evdepth.apps.cli.OutputDirCheck
