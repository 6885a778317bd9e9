# DSEC (Gehrig et al., RA-L 2021): the left event camera (cam0) rectified to camRect0 through each sequence's
# rectify_map.h5, with the disparity GT of the left event camera as depth = f*b / disparity (f*b from the
# Q matrix disparity_to_depth.cams_03 of calibration/cam_to_cam.yaml). Reader: evdepth.data.sources.dsec.
# Layout: <root>/<split_folders[split]>/<sequence>/{events/left/events.h5, events/left/rectify_map.h5,
# calibration/cam_to_cam.yaml, disparity/event/*.png, disparity/timestamps.txt} (test sequences: no disparity).
kind: dsec
name: dsec
root: ???              # folder holding the split folders (train/, test/) of unpacked DSEC sequences
height: 480            # px, rectified image (camRect0); a calibration of another size is an error
width: 640
bin_duration: 0.01     # s (the paper's 10 ms bins)
bin_cap: 100000        # max events per bin: a bin ends early after 100k events (no event is dropped)
# The splits whose bins the cap shapes. The paper caps the bins in its "Training" paragraph and the
# authors' dsec.py caps the training bins only (count_thresh), so the validation and test bins are uniform
# 10 ms (the benchmark's 100 ms timestamps fall on their edges). [train, val, test]: cap every split.
bin_cap_splits: [train]
# GT disparity is scored at the end of the bin whose span [start, end) holds its timestamp (the latest
# frame of a bin if several: the authors' dsec.py; the paper does not say); nearest_edge: the nearest edge.
gt_timing: bin_end
# Count frames remapped to camRect0 with nearest-neighbour sampling (integer counts, the authors'
# cv2.INTER_NEAREST); bilinear: this project's earlier interpolation.
count_remap: nearest
min_events_per_bin: 10
chunk_events: 1000000  # events read per HDF5 slice (bounded memory)
split_folders: {train: train, val: train, test: test}   # folder under root of each split's sequences
sequences:
  # The paper's training set (supplement, "Training"): the daylight sequences interlaken_00_* and
  # zurich_city_{04,05,06,07,08,11}_* of DSEC's training set (the authors' dsec.py also trains on
  # zurich_city_01_a, "darkish"; the paper's list is followed).
  train: [interlaken_00_c, interlaken_00_d, interlaken_00_e, interlaken_00_f, interlaken_00_g,
    zurich_city_04_a, zurich_city_04_b, zurich_city_04_c, zurich_city_04_d, zurich_city_04_e,
    zurich_city_04_f, zurich_city_05_a, zurich_city_05_b, zurich_city_06_a, zurich_city_07_a,
    zurich_city_08_a, zurich_city_11_a, zurich_city_11_b, zurich_city_11_c]
  # The paper's validation sequence (a training sequence with disparity GT).
  val: [thun_00_a]
  # The 12 sequences of the DSEC disparity benchmark (events only; scored by the submission server).
  test: [interlaken_00_a, interlaken_00_b, interlaken_01_a, thun_01_a, thun_01_b, zurich_city_12_a,
    zurich_city_13_a, zurich_city_13_b, zurich_city_14_a, zurich_city_14_b, zurich_city_14_c,
    zurich_city_15_a]
