# UZH-FPV drone racing (Delmerico et al., ICRA 2019): the DAVIS346 events of the indoor forward-facing
# flights (Leica pose GT where the *_with_gt archives have it), under the paper's protocol: the authors'
# preprocessing (get_uzh_fpv.py) crops the raw sensor to rows 2..258 x columns 13..333 and keeps every
# second pixel (events on the other pixels are dropped, K halved), then rectifies the 128 x 160 grid
# (equidistant model); 10 ms bins from 30 s after the first event (20 s for indoor_forward_12_davis).
# Reader: evdepth.data.sources.uzh_fpv. Layout: <root>/<sequence>/events.txt (+ groundtruth.txt in the
# *_davis_with_gt archives; the *_davis archives have none) and <root>/<calibration> (the Kalibr camchain of
# indoor_forward_calib_davis).
# Or the published ROS bags <root>/<sequence>.bag (e.g. indoor_forward_3_davis_with_gt.bag) in place of the
# sequence folders: the same events and GT poses (docs/design.md §9.5).
kind: uzh_fpv
name: uzh_fpv
root: ???              # folder holding the unpacked sequence folders (or bags) and the calibration folder
# text (<root>/<sequence>/events.txt, groundtruth.txt) or bag (<root>/<sequence>.bag); null: the one there
# for each sequence (an error naming both where both are).
format: null
# The bags' topics (events: the rpg DVS driver's; pose: the Leica GT, absent from the *_davis bags).
bag_topics:
  events: /dvs/events       # dvs_msgs/EventArray
  pose: /groundtruth/pose   # geometry_msgs/PoseStamped, the body (IMU) pose like groundtruth.txt
calibration: indoor_forward_calib_davis   # camchain YAML under root, or a folder with one camchain*.yaml
raw_height: 260        # px, the DAVIS346 sensor; a calibration of another resolution is an error
raw_width: 346
# How the sensor becomes the 128 x 160 image:
#   raw_crop_subsample (the authors'): crop the RAW pixels to `crop`, keep the events of every second pixel
#     (x - left and y - top even; about 3/4 of the events in the crop are dropped, counted in the file's
#     provenance), K cropped and halved, then rectify that grid;
#   rectify_crop_pool (this project's earlier way): rectify the full sensor, crop the rectified image,
#     2 x 2-pool (every event in the crop is kept: about 4x the events per bin of the authors' way).
preprocess: raw_crop_subsample
crop: [2, 13, 258, 333]   # [top, left, bottom, right] (raw pixels, or rectified for rectify_crop_pool)
subsample: 2           # raw_crop_subsample: every 2nd pixel; rectify_crop_pool: 2 x 2 blocks
height: 128            # px, the output image (crop / subsample)
width: 160
start_offset: 30.0     # s after the first event where the conversion starts (the take-off is left out)
start_offsets: {indoor_forward_12_davis: 20.0}   # per-sequence start offsets (the authors' get_uzh_fpv.py)
bin_duration: 0.01     # s (the paper's 10 ms bins)
bin_cap: null          # max events per bin (null = no cap)
bin_cap_splits: [train, val, test]   # splits whose bins the cap shapes (no cap here: no effect)
gt_timing: bin_end     # no depth GT in UZH-FPV: kept for the converter (see conf/dataset/mvsec.yaml)
# Count frames remapped to the rectified grid with nearest-neighbour sampling (the authors' cv2.INTER_NEAREST).
count_remap: nearest
# Splits whose sequences must have groundtruth.txt (the paper trains on three flights without GT).
require_gt: [val, test]
min_events_per_bin: 10
chunk_lines: 1000000   # lines of events.txt parsed at a time, or events of bag messages (bounded memory)
sequences:
  # The paper's lists (supplement, "Training"; the authors' get_uzh_fpv.py has the same).
  train: [indoor_forward_3_davis_with_gt, indoor_forward_5_davis_with_gt, indoor_forward_6_davis_with_gt,
    indoor_forward_7_davis_with_gt, indoor_forward_9_davis_with_gt, indoor_forward_8_davis,
    indoor_forward_11_davis, indoor_forward_12_davis]
  val: [indoor_forward_10_davis_with_gt]
  test: []
