# PLOT on KITTI (object benchmark with adjacent raw frames), the paper's settings.
#
#   plot-train label --layout kitti-object --data KITTI_ROOT --config configs/kitti_plot.yaml \
#       --weights WEIGHTS_DIR --out out/kitti_plot
#
# Sections: `plot` holds PlotConfig keys (plot_train/plot/config.py); `perception` holds the
# arguments of plot_train.perception.registry.build_perception (command-line --segmenter / --depth /
# --tracker / --weights override it). Weights layout: see docs/label_your_own_video.md.
# Paper: PLOT.tex, appendix "Implementation details" and "Hyperparameters for Pseudo-labeling".

plot:
  window: 20                  # 20-frame tracking windows (Tab. 5 of the paper)
  prompts: [Car, Pedestrian]  # driving benchmarks: 'Car'/'Vehicle' and 'Pedestrian'
  visibility_threshold: 0.6   # track visibility for camera motion (Eq. 4)
  background_max_depth: 50.0  # m; deeper background points left out of camera motion
  hungarian_iou: 0.4          # tracklet vs detection IoU in Hungarian matching (Eq. 2)
  max_missed: 4               # unmatched for 4 consecutive frames -> left the scene
  min_track_length: 5         # tracklets shorter than 5 frames dropped
  moving_displacement: 2.0    # m; moving when the world displacement exceeds this
  with_scale: false           # SE(3) camera/object motion (Sim(3) is the optional scale term)

perception:
  segmenter: grounded-sam     # GroundingDINO + SAM: DIR/grounding-dino/, DIR/sam/
  depth: unidepth             # UniDepth with the ground-truth intrinsics on driving benchmarks: DIR/unidepth/
  tracker: alltracker         # dense point tracking: DIR/alltracker.pth (+ option repo=PATH_TO_CLONE)
  device: auto
  segmenter_options:
    box_threshold: 0.3
    text_threshold: 0.25
    class_phrases:
      Car: [car, vehicle]
      Pedestrian: [pedestrian]
  depth_options: {}
  tracker_options:
    window_len: 16            # AllTracker's demo defaults
    iters: 4
    image_size: 1024
    visibility_threshold: 0.6 # on confidence x visibility (AllTracker's test_dense_on_sparse.py)
