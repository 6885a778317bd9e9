# A UZH-FPV drone racing bag (the DAVIS 346 of the "davis" recordings): its topic layout as a preset of
# dataset=rosbag. evdepth-data dataset=rosbag_uzh_fpv dataset.path=<indoor_forward_3_davis_with_gt.bag>
# The paper's recipe reads the same bags through dataset=uzh_fpv (dataset.root holding them, with the calib).
defaults:
  - rosbag
  - _self_

name: rosbag_uzh_fpv
events_topic: /dvs/events
camera_info_topic: /dvs/camera_info
pose_topic: /groundtruth/pose
