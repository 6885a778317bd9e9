# evdepth-infer: run a trained network on a recording, ground truth or not, and look at what it predicts
# (docs/design.md §8.5): per sequence an MP4 with a frame per bin (the bin's events, the image of warped events
# with the predicted flow, inverse depth with a colour bar; the time on each frame) under videos/, a PNG of
# every png_every-th bin under frames/, infer.json (bins/s), all in the Hydra run dir; logged into the
# checkpoint's MLflow run when there is one (artifacts infer/).
#   evdepth-infer ckpt=outputs/.../checkpoints/last.ckpt dataset=aedat4 dataset.path=<recording.aedat4>
#   evdepth-infer run_id=<mlflow run id> data_path=<sequence .h5 or a folder of them>
#   evdepth-infer ckpt=net.pt dataset=synthetic_street split=test max_sequences=1 +live=true   # Rerun viewer
# +live=true also streams every frame to a Rerun viewer (pip install 'evdepth[live]'), see rerun: below.
defaults:
  - dataset: null      # the recording(s): dataset=<name> (converted / generated once into the cache), or data_path
  - model: depth_pose_net
  - backend: kernel    # warps the events for the IWE (identical images with naive / batched)
  - loss: default      # loss.window: T, bins per window (the network runs as in evaluation, the IWE warps a
                       # window to every edge, base T); loss.motion: the IWE's motion model
  - _self_

ckpt: null            # Lightning checkpoint (net under "net.") or a plain state_dict file
run_id: null          # MLflow run whose checkpoint artifact is used (instead of ckpt)
ckpt_artifact: null   # artifact path of that checkpoint (null: the run's last.ckpt, else its last *.ckpt)
tracking_uri: null    # MLflow store (null: MLFLOW_TRACKING_URI or the project-local default)
log_to_run: true      # log the videos, PNGs and infer.json into the checkpoint's MLflow run when there is one

# Data: the `split` of the cached `dataset` (converted or generated on first use, as evdepth-eval does), unless
# data_path is given (a sequence file, or a folder of *.h5 sequence files). A checkpoint records no data to run
# on: name one of the two.
split: ${oc.select:dataset.split,test}   # a recording's own split (aedat4: dataset.split), else test
data_path: null
cache_root: ${oc.env:EVDEPTH_DATA_DIR,data_cache}
num_workers: 2        # dataset generation processes
max_sequences: null   # only the first N sequences
max_bins: null        # and only the first N bins of each
min_events_per_bin: ${oc.select:dataset.min_events_per_bin,10}   # empty-bin threshold (docs/design.md §2)

device: auto          # auto (cuda if available), cpu, cuda, cuda:1, ...
threads: 1            # torch CPU threads (intra-op) of the network; the drawing and encoding run in a second
                      # thread beside it (on 2 cores: one each); null keeps torch's default

png_every: 50         # N: a PNG of the frame of bins N-1, 2N-1, ... (null: no PNGs)
video:
  fps: null           # frames per second (null: real time, 1 / bin duration)
  codec: mp4v         # OpenCV fourcc of the MP4
render:
  scale: 2            # panel enlargement (nearest pixel)
  near_depth: null    # depth [the network's unit] drawn at full brightness (the colour bar's top is 1 / it);
                      # null: the near_percentile of the first window's depth, fixed for the whole video
  near_percentile: 1.0
rerun:                # with +live=true
  application_id: evdepth-infer
  connect: null       # gRPC URL of a running viewer (e.g. rerun+http://127.0.0.1:9876/proxy); null: spawn one
  save: null          # write an .rrd file (open it with `rerun <file>`) instead of streaming to a viewer
progress: true

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${evdepth.run_suffix:}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}_${evdepth.run_suffix:}
  callbacks:
    output_dir:
      _target_: evdepth.apps.cli.OutputDirCheck
  help:
    app_name: evdepth-infer
    header: |
      evdepth-infer: run a trained network on a recording (ground truth or not) and write a video and PNGs
      of the events, the image of warped events and the inverse depth, with bins/s.
      Name the checkpoint (ckpt=<file> or run_id=<MLflow run>) and the data (dataset=<name> with its
      dataset.path / dataset.root, or data_path=<sequence .h5 or folder>), e.g.
        evdepth-infer ckpt=<run>/checkpoints/last.ckpt dataset=aedat4 dataset.path=<rec.aedat4>
      +live=true also streams every frame to a Rerun viewer (pip install 'evdepth[live]'; rerun.* below).
