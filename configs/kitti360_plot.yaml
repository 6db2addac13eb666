# PLOT on KITTI-360, the protocol of VSRD / MonoSOWA and the paper's settings.
#
#   plot-train label --layout kitti360 --data KITTI360_ROOT --config configs/kitti360_plot.yaml \
#       --weights WEIGHTS_DIR --out out/kitti360_plot
#
# Perspective camera 00; training sequences 0000 0002 0004 0005 0006 0009, test sequence 0010
# (the loader's split; boxes converted to KITTI conventions). Long sequences are split into
# non-overlapping 20-frame windows. Sections as in configs/kitti_plot.yaml.

plot:
  window: 20                  # non-overlapping 20-frame windows on the long sequences
  prompts: [Car, Pedestrian]  # the paper reports 'Car' on KITTI-360; the prompt keeps Pedestrian as on KITTI
  visibility_threshold: 0.6
  background_max_depth: 50.0
  hungarian_iou: 0.4
  max_missed: 4
  min_track_length: 5
  moving_displacement: 2.0
  with_scale: false

perception:
  segmenter: grounded-sam
  depth: unidepth             # ground-truth intrinsics of camera 00
  tracker: alltracker
  device: auto
  segmenter_options:
    box_threshold: 0.3
    text_threshold: 0.25
    class_phrases:
      Car: [car, vehicle]
      Pedestrian: [pedestrian]
  depth_options: {}
  tracker_options:
    window_len: 16
    iters: 4
    image_size: 1024
    visibility_threshold: 0.6
