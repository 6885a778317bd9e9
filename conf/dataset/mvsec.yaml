# MVSEC (Zhu et al., RA-L 2018): the left DAVIS346 of the car sequences, rectified (equidistant model) and
# cropped, with GT depth (depth_image_rect) and poses. Reader: evdepth.data.sources.mvsec.
# Layout: <root>[/<scene>]/{<seq>_data.hdf5, <seq>_gt.hdf5, <scene>_calib/} (scene = outdoor_day, ...), with
# <scene>_calib/{camchain-imucam-<scene>.yaml, <scene>_left_x_map.txt, <scene>_left_y_map.txt}.
# Or the same sequences as ROS bags, <seq>_data.bag and <seq>_gt.bag, beside the same <scene>_calib/ folder:
# the same events, depth and poses (docs/design.md §9.5).
#   evdepth-data dataset=mvsec dataset.root=/data/mvsec
kind: mvsec
name: mvsec
root: ???              # folder holding the MVSEC files (directly or in one folder per scene)
# hdf5 (<seq>_data.hdf5, <seq>_gt.hdf5) or bag (<seq>_data.bag, <seq>_gt.bag); null: the one the folder
# holds for each sequence (an error naming both files where it holds both).
format: null
# The published bags' topics (daniilidis-group/mvsec website/content/data_format/index.md and
# tools/mvsec_simple_reader/mvsec_h5py.py, which wrote the HDF5 files from these bags).
bag_topics:
  events: /davis/left/events          # dvs_msgs/EventArray, in <seq>_data.bag
  depth: /davis/left/depth_image_rect  # sensor_msgs/Image 32FC1 [m] on the rectified grid, in <seq>_gt.bag
  pose: /davis/left/pose              # geometry_msgs/PoseStamped (Cartographer), in <seq>_gt.bag
raw_height: 260        # px, the DAVIS346 sensor; a calibration or map of another size is an error
raw_width: 346
# [top, left, bottom, right] of the rectified 260 x 346 image (bottom/right exclusive): the paper's 192 x 344.
# Our choice of placement: the top 192 rows (the car bonnet fills the rows below) and one column off each
# side; the paper does not say where its crop sits.
crop: [0, 1, 192, 345]
height: 192            # px, the output image (the crop's size; divisible by 8 for the network)
width: 344
gt_rows: null          # GT depth is zeroed from this output row down (null = keep all rows of the crop)
bin_duration: 0.02     # s: the paper's 20 ms bins (supplement, "Training"; the authors' time_window: 0.02)
bin_cap: null          # max events per bin (null = no cap)
bin_cap_splits: [train, val, test]   # splits whose bins the cap shapes (no cap here: no effect)
# GT depth is scored at the end of the bin whose span [start, end) holds its timestamp (the latest frame
# of a bin if several: the authors' mvsec.py; the paper does not say); nearest_edge: the nearest bin edge.
gt_timing: bin_end
# Count frames: counted on raw pixels and remapped to the rectified grid with nearest-neighbour sampling
# (integer counts, the authors' cv2.INTER_NEAREST); bilinear: this project's earlier interpolation.
count_remap: nearest
min_events_per_bin: 10
chunk_events: 1000000  # event rows read per HDF5 slice, or events per chunk of bag messages (bounded memory)
pose_convention: camera_to_world   # how davis/left/pose is stored: camera_to_world or world_to_camera
require_gt: true       # a sequence without <seq>_gt.hdf5 (or .bag) is an error (false: convert it without GT)
sequences:
  train: [outdoor_day2]
  val: []
  test: [outdoor_day1, outdoor_night1]
# Span to convert per sequence, [start, end] in seconds after its first event (others: the whole sequence).
spans:
  outdoor_day2: [45.0, 650.0]
