# A ROS bag (ROS 1 .bag file or ROS 2 folder), read by the pure-Python `rosbags` package: events of type
# dvs_msgs/EventArray or event_camera_msgs/EventPacket (evt3), optional calibration, GT poses and depth.
# One bag is one recording: evdepth-data dataset=rosbag dataset.path=<bag> dataset.events_topic=<topic>.
# Reader: evdepth.data.sources.rosbag (docs/design.md §9.5). Presets: rosbag_mvsec, rosbag_uzh_fpv.
kind: rosbag
name: rosbag
path: ???              # the .bag file or ROS 2 bag folder
split: train           # the split the recording belongs to (train, val or test)
events_topic: null     # dvs_msgs/EventArray or event_camera_msgs/EventPacket (null: the bag's only one)
camera_info_topic: null  # sensor_msgs/CameraInfo: the calibration where `calibration` is null (null: none)
pose_topic: null       # geometry_msgs/PoseStamped GT camera-to-world poses (null: none)
depth_topic: null      # sensor_msgs/Image 32FC1 GT depth [m] on the rectified sensor (null: none)
gt_path: null          # a second bag holding the pose and depth topics (null: dataset.path)
# Calibration: a YAML (K 3x3, distortion_model radtan|equidistant|none, distortion_coeffs, resolution
# [width, height]) or a DV calibration XML. null: the CameraInfo topic, else an ideal pinhole centred on
# the sensor with the assumed focal length below (a warning; recorded in the provenance).
calibration: null
calibration_camera: null  # the camera node of a DV calibration XML holding several (null: its only one)
focal_length: null     # px of the raw sensor, assumed only without calibration (null: from the field of view)
assumed_hfov_deg: 90.0 # without calibration and focal_length: f = (sensor width / 2) / tan(hfov / 2)
crop: null             # [top, left, bottom, right] of the rectified sensor image (null: all of it, fitted below)
subsample: 1           # every n-th pixel (a 346 x 260 DAVIS: 1)
# The output size must be a multiple of this (the depth network halves its input 3 times: 8); a sensor that
# is not a multiple of subsample x size_multiple is centre-cropped to one (logged, in the provenance).
size_multiple: 8
height: null           # px of the output; null: what the sensor, crop and subsample give (else checked)
width: null
max_time_gap_s: 10.0   # a larger step between events is refused (a time that went backwards or overflowed)
bin_duration: 0.01     # s
bin_cap: null          # max events per bin (null = no cap)
min_events_per_bin: 10
chunk_events: 1000000  # events per chunk handed to the converter (whole messages)
