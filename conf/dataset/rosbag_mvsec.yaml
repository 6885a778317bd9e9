# An MVSEC sequence as published in bags (the left DAVIS 346): events and calibration in
# <sequence>_data.bag, GT pose and depth in <sequence>_gt.bag; its topic layout as a preset of dataset=rosbag.
# evdepth-data dataset=rosbag_mvsec dataset.path=<outdoor_day2_data.bag> dataset.gt_path=<outdoor_day2_gt.bag>
# The paper's recipe reads the same bags through dataset=mvsec (dataset.root holding them, with the calib).
defaults:
  - rosbag
  - _self_

name: rosbag_mvsec
events_topic: /davis/left/events
camera_info_topic: /davis/left/camera_info
pose_topic: /davis/left/pose
depth_topic: /davis/left/depth_image_rect
