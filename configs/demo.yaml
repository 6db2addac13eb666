# The end-to-end demo (`plot-train demo`, the README's first command): a small synthetic world,
# PLOT labels from the simulated segmenter and depth (`default` preset) with the real OpenCV flow
# tracker, the small CPU detector trained on those labels, and the standalone comparison.
# `world:` is read by the demo only; the rest is a training config (plot_train/train/config.py).
# The small recipe (issue 17; docs/RESULTS.md "The demo over seeds" has what each change is for and
# what it measured): validation on 4 whole sequences (10 x 40 frames, val_fraction 0.4: 80 val
# keyframes, 120 train) instead of 2, so that no single car decides the AP; 40 epochs; and these
# departures from the official MonoDETR recipe, each a switch whose default is the official one
# (configs/monodetr_kitti.yaml keeps them all):
#   model.backbone.name regnet_x_400mf a lighter body: the step runs 1.54x (1 thread) / 1.20x (2
#                                      threads) the images/s of the resnet18 recipe here, so 40
#                                      epochs fit in about the time 30 took (official: resnet50,
#                                      pretrained)
#   model.loss.depth_branch_weight 1   the direct and the map depth each supervised alone (official: the mean only)
#   model.depth.sample_in_range true   the map's value at object centres over in-range bins only
#   model.depth.align_corners false    the map read at the pixel under the centre (official: True)
#   model.direct_depth_prior 20        the direct depth starts at 20 m, not ~1 m
#   model.initial_box [0.09, 0.2]      the first 2D box starts at the median training car's size
#                                      (37 x 25 px of 416 x 128), not the official 99 x 30 px
#   optim.decay_norms false            no weight decay on norm scales (biases: none, as official)
#   optim.ema_decay 0.995              validate and finish with the weights' moving average over
#                                      ~200 steps (official: the raw weights), so that the last
#                                      epoch does not swing with its last batches
#   optim.lr 1e-3, warmup_epochs 5     5x the official 2e-4, reached along MonoDETR's own 5-epoch
#                                      cosine warmup from 1e-5 (its `warmup: True`; official: 2e-4,
#                                      no warmup): a from-scratch body with 1,200 steps is
#                                      under-trained at 2e-4, and 1e-3 without the warmup swung
#                                      from seed to seed (round 4 of "The demo over seeds")
# 50 queries x 11 groups are the official values again (the previous small recipe had 20 x 3): over
# seeds they gave the same mean AP with a far smaller spread (docs/RESULTS.md).
world:
  full:  {sequences: 10, frames: 40, width: 624, height: 188, n_objects: 14, keyframe_stride: 2, keyframe_margin: 0, val_fraction: 0.4, seed: 2026, scene: classic}
  quick: {sequences: 2, frames: 40, width: 416, height: 128, n_objects: 10, keyframe_stride: 2, keyframe_margin: 0, seed: 2026, scene: classic}
  quick_epochs: 20
seed: 0
model:
  num_classes: 3
  d_model: 64
  nheads: 4
  enc_layers: 1
  dec_layers: 2
  dim_feedforward: 128
  dropout: 0.0
  num_queries: 50
  group_num: 11
  backbone: {name: regnet_x_400mf, pretrained_path: null, norm: group_norm, freeze_stem: false}
  depth: {num_bins: 80, depth_min: 0.001, depth_max: 60.0, align_corners: false, sample_in_range: true}
  direct_depth_prior: 20.0
  initial_box: [0.09, 0.2]
  loss: {depth_branch_weight: 1.0}
  decode: {topk: 50, threshold: 0.2}
data:
  root: runs/demo/world/object/training   # the demo points this at the world it writes
  train_split: train
  val_split: val
  resolution: [416, 128]
  classes: [Car, Pedestrian, Cyclist]
  batch_size: 4
  num_workers: 0
augment: {enabled: true, photometric: true, flip_prob: 0.5, crop_prob: 0.5, scale: 0.05, shift: 0.05}
optim: {lr: 0.001, warmup_epochs: 5, weight_decay: 0.0001, decay_rate: 0.1, decay_epochs: [32], decay_norms: false, ema_decay: 0.995}
trainer: {max_epochs: 40, precision: 32-true, log_every_n_steps: 5, check_val_every_n_epoch: 5}
eval: {iou_thresholds: [0.5, 0.3]}
pseudo:
  cache: null                             # null: WORLD/label_cache (the demo puts it in its output folder)
  window_mode: sequence
  window: 20
  plot: {}
  perception:
    segmenter: sim
    depth: sim
    tracker: flow
    segmenter_options: {preset: classic}    # pinned to the world and noise before issue 15 (the
    depth_options: {preset: classic}        # dense scene and monocular-like `default` are not yet the demo's)
