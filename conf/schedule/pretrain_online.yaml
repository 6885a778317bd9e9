# Pretrain offline on dataset A (the `dataset` group), then learn online on stream B (`stream_dataset`,
# another domain of the synthetic world) from that checkpoint; compared with the frozen pretrained net
# (PT), online learning from it (PT+OL) and online learning from scratch (TFS). One parent MLflow run,
# one child run per stage / variant; the parent holds the comparison plot.
# Resume a killed run (finished stages are kept, the interrupted one continues from its checkpoint):
#   evdepth-train schedule=pretrain_online <the same overrides> resume=<its run dir>
defaults:
  - online
  - offline@pretrain    # the offline stage on dataset A: the offline schedule's optimiser (the top-level `data`,
                        # `trainer` and `loss` settings apply)
  - /dataset@stream_dataset: synthetic_checker
  - _self_

kind: pretrain_online
variants: [PT, PT+OL, TFS]
stream_dataset:         # stream B: same sensor as dataset A
  name: stream_${schedule.stream_dataset.sim.scene}
  height: ${dataset.height}
  width: ${dataset.width}
  bin_duration: ${dataset.bin_duration}
  sequence_duration: ${dataset.sequence_duration}
  splits: {train: 10, val: 0, test: 2}
