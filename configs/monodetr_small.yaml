# A small CPU configuration for tests and the demo: ResNet-18 from scratch (GroupNorm: batches are
# tiny), 416 x 128 input, d_model 64, 1 encoder / 2 decoder layers, 20 queries x 3 groups.
# The small recipe's departures from the official one (see configs/demo.yaml and docs/RESULTS.md
# "The demo over seeds"): per-branch depth loss, in-range depth-map read at centres, pixel-exact
# align_corners false, a 20 m direct-depth prior, a car-sized initial 2D box, no weight decay on
# norm scales.
seed: 0
model:
  num_classes: 3
  d_model: 64
  nheads: 4
  enc_layers: 1
  dec_layers: 2
  dim_feedforward: 128
  dropout: 0.0
  num_queries: 20
  group_num: 3
  backbone: {name: resnet18, pretrained_path: null, norm: group_norm, freeze_stem: false}
  depth: {num_bins: 80, depth_min: 0.001, depth_max: 60.0, align_corners: false, sample_in_range: true}
  direct_depth_prior: 20.0
  initial_box: [0.09, 0.2]
  loss: {depth_branch_weight: 1.0}
  decode: {topk: 50, threshold: 0.2}
data:
  root: data/kitti/training
  train_split: train
  val_split: val
  resolution: [416, 128]
  classes: [Car, Pedestrian, Cyclist]
  batch_size: 4
  num_workers: 0
augment: {enabled: true, photometric: true, flip_prob: 0.5, crop_prob: 0.5, scale: 0.05, shift: 0.05}
optim: {lr: 0.0002, weight_decay: 0.0001, decay_rate: 0.1, decay_epochs: [125, 165], decay_norms: false}
trainer: {max_epochs: 20, precision: 32-true, log_every_n_steps: 5, check_val_every_n_epoch: 1}
eval: {iou_thresholds: [0.5, 0.3]}
