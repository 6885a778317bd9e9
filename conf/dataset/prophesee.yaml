# A Prophesee RAW recording (EVT 2.0 / 2.1 / 3.0, Metavision or OpenEB `.raw`; the header gives the format and
# the sensor size), decoded by `evt3` (EVT 3.0) and `faery` (EVT 2.x). One file is one recording:
# evdepth-data dataset=prophesee dataset.path=<recording.raw>. Reader: evdepth.data.sources.prophesee
# (docs/design.md §9.5).
kind: prophesee
name: prophesee
path: ???              # the .raw recording
split: train           # the split the recording belongs to (train, val or test)
# Calibration: a YAML (K 3x3, distortion_model radtan|equidistant|none, distortion_coeffs, resolution
# [width, height]) or a DV calibration XML (OpenCV FileStorage). null: an ideal pinhole centred on the
# sensor with the assumed focal length below (a warning; recorded in the provenance).
calibration: null
calibration_camera: null  # the camera node of a DV calibration XML holding several (null: its only one)
focal_length: null     # px of the raw sensor, assumed only when calibration is null (null: from the field of view)
assumed_hfov_deg: 90.0 # without calibration and focal_length: f = (sensor width / 2) / tan(hfov / 2)
crop: null             # [top, left, bottom, right] of the rectified sensor image (null: all of it, fitted below)
subsample: 4           # every 4th pixel: 1280 x 720 (IMX636) -> 320 x 176, 640 x 480 (Gen3) -> 160 x 120
# The output size must be a multiple of this (the depth network halves its input 3 times: 8); a sensor that
# is not a multiple of subsample x size_multiple is centre-cropped to one (logged, in the provenance).
size_multiple: 8
height: null           # px of the output; null: what the sensor, crop and subsample give (else checked)
width: null
max_time_gap_s: 10.0   # a larger step between events is refused (a time that went backwards or overflowed)
bin_duration: 0.01     # s
bin_cap: null          # max events per bin (null = no cap)
min_events_per_bin: 10
chunk_events: 1000000  # events per chunk handed to the converter (whole decoder batches)
