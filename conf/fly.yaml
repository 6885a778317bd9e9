# evdepth-fly: closed-loop obstacle avoidance in simulation (docs/design.md §15): the paper's depth-based yaw
# controller flies a drone at constant speed and height through randomised obstacle arenas, steering by GT depth
# (gt) or by the network run on every event bin (pt: pre-trained, frozen; pt_ol: pre-trained, learning online;
# tfs: from scratch, learning online); a safety pilot intervenes from GT geometry. Figures 5 (left) and 6.
#   evdepth-fly experiment=fly_smoke                  # all four modes, tiny, a few minutes on 2 CPU cores
#   evdepth-fly ckpt=outputs/.../checkpoints/last.ckpt
#   evdepth-fly modes=[gt] flights=3
defaults:
  - dataset: synthetic_flight     # the camera (height, width, bin_duration) and the arena (sim: flight_* scene)
  - model: depth_pose_net
  - backend: kernel               # CM backend of online learning (pt_ol, tfs)
  - loss: default                 # the CM loss of online learning; its window T = bins per learning step
  - controller: default           # ControllerConfig (evdepth.fly.controller): the paper's K, λ_goal, λ_avoid, α, σ;
                                  # `evdepth-fly --cfg job --package controller` prints them
  - pilot: default                # PilotConfig (evdepth.fly.pilot): the safety pilot (GT geometry)
  - logger: mlflow
  - _self_
  - experiment: null

modes: [gt, pt, pt_ol, tfs, straight]  # any of these; straight: a constant depth (fly/modes.py)
flights: 10                       # per mode; flight i flies in the arena of seed seed + i in every mode
seed: 0
duration: 60.0                    # simulated seconds per flight
warmup: 0.5                       # s at the start of every flight (every mode) flown straight while the depth
                                  # source runs: a recurrent network starts from zero hidden state, and ESIM
                                  # from its first frame; these bins count for no autonomous segment
ckpt: null                        # evdepth-train checkpoint (or state_dict) of pt and pt_ol, trained at dataset.height x width
allow_random_checkpoint: false    # true: without ckpt, pt and pt_ol fly a random network (plumbing checks only)
threads: null                     # torch CPU threads (intra-op; also the kernel's); null keeps torch's default;
                                  # with online.asynchronous each of its two threads gets this many

dataset:
  sim:
    obstacle_distance_max: 30.0   # m: obstacles anywhere in the arena (the layout keeps them clear of the start only)
    # The arena of the paper's kind (issue 29: "a textured room with a handful of obstacles"; the paper names
    # its wall and poles): 8 poles (radius 0.06-0.25 m, floor to ceiling) in the 14 x 10 m room, no boxes
    # or thin panels, with arena.obstacle_gap between them. The dataset's 28 obstacles and panels made GT depth
    # need the pilot every 2.9 m, 92 % of the time at obstacles; 4 tall boxes + 4 poles left GT grazing box
    # corners (8 of 25 interventions on seeds 0-19, docs/benchmarks.md §7.1); poles only: 5 of 25.
    n_boxes: 0
    flight_panels: 0
    n_poles: 8
    max_time_step: 0.02           # s: adaptive render step ceiling of one bin; at 0.5 m/s the image-motion and
                                  # log-intensity limits (max_px_step, max_log_step) set the renders (about 5 per bin)
    renderer: compiled            # the C++ renderer (built on first use, needs a C++ compiler; renderer=numpy without
                                  # one): the same frames within float32 rounding, several times faster (design §9.3)

perception:                       # the network's depth for the controller (modes pt, pt_ol, tfs)
  depth_scale: calibrate          # metres per unit of network depth (monocular depth has no scale; alpha is in 1/m):
                                  # a number, or `calibrate`: the median GT / prediction scale of the checkpoint's
                                  # network on one calibration flight, applied to every network mode
  calibration:
    seed: 1000                    # arena of the calibration flight (apart from the study's seeds)
    duration: 10.0                # s
  check_every: 5                  # bins between in-flight depth checks against GT (AbsRel in the table)

arena:
  start: null                     # null: drawn per flight; or [x m, y m, heading deg] for every flight
  start_margin: 1.5               # m from the walls, for a drawn start
  start_clear: 2.0                # m straight ahead of the start kept free of obstacles: more than the warm-up's
                                  # path plus what the pilot checks ahead (0.25 + 0.5 + 0.3 m at the defaults)
  height: 1.3                     # m, flight height
  obstacle_gap: 1.0               # m between obstacles' footprints and from them to the walls (gaps to fly through)

drone:
  speed: 0.5                      # m/s, constant forward speed
  time_constant: 0.1              # s, first-order yaw-rate response
  radius: 0.15                    # m, contact (collision) when closer than this to an obstacle or wall
  pitch_deg: 0.0                  # camera tilt, > 0 looks down

online:                           # online learning in pt_ol and tfs (docs/design.md §7.2)
  carry_over: true                # the weights learned in flight i fly on in flight i + 1 (one learning drone
                                  # over the study, as in the paper); false: every flight starts from its init
  lr: 1.0e-5                      # Adam (the loss and its window: the loss group)
  grad_clip: 1.0
  fused_adam: true
  asynchronous: false             # true: each learning step runs in a background thread while the next window
                                  # flies, with a fixed one-step lag (window w + 1 flies with the weights after
                                  # step w - 1; reproducible); torch's `threads` then serve each of the two
                                  # threads (threads=1: one core each). false: the serial loop (docs/design.md §15)

record:
  flights: 1                      # flights per mode written as sequence files (null: all; 0: none)
  compression: lzf                # null, lzf, gzip
plots:
  top_views: 2                    # Figure 6 top views per mode (its first flights)
  dpi: 120
heldout:                          # the held-out test flight and the checkpoints scored on it (fly/heldout.py):
  _target_: evdepth.fly.heldout.HeldOutConfig  # Figures 5 (right) and 7, modes pt_ol and tfs
  enabled: true
  seed: 2000                      # arena of the test flight (another obstacle placement than the study's seeds)
  duration: 10.0                  # s, flown once per study by GT depth, recorded
  every: 50                       # learning steps between checkpoints (steps of the mode, over its flights) ...
  max_step: 300                   # ... from step 0 up to this one (the paper: 300 steps, about 100 s)
  figure_bins: 3                  # test bins shown in Figure 7
  steering_min_rate: 0.1          # rad/s: |GT yaw command| from which a test bin is a turn in the steering
                                  # agreement (fly/steering.py: how the controller would steer on each checkpoint)
bootstrap:                        # paired bootstrap 95 % intervals of PT/TFS, PT+OL/PT, GT/TFS (fly/bootstrap.py)
  _target_: evdepth.fly.bootstrap.BootstrapConfig
  resamples: 2000
  confidence: 0.95
  seed: 0

logger:
  experiment_name: fly

hydra:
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
    app_name: evdepth-fly
    header: |
      evdepth-fly: closed-loop obstacle avoidance in simulation (modes gt, pt, pt_ol, tfs), safety-pilot
      interventions counted. Override any key (e.g. modes=[gt,pt] flights=3 ckpt=<file>).
