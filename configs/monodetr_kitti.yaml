# MonoDETR on KITTI, official sizes (ZrrSkywalker/MonoDETR configs/monodetr.yaml, kitti_dataset.py).
# The official run starts from an ImageNet ResNet-50: put a local torchvision checkpoint path in
# model.backbone.pretrained_path (nothing is downloaded); without one the backbone trains from scratch.
seed: 444
model:
  num_classes: 3
  d_model: 256
  nheads: 8
  enc_layers: 3
  dec_layers: 3
  dim_feedforward: 256
  dropout: 0.1
  num_feature_levels: 4
  enc_n_points: 4
  dec_n_points: 4
  num_queries: 50
  group_num: 11
  num_heading_bins: 12
  backbone: {name: resnet50, pretrained_path: null, norm: frozen_bn, freeze_stem: true}
  depth: {num_bins: 80, depth_min: 0.001, depth_max: 60.0}
  loss: {class_weight: 2, box_weight: 5, giou_weight: 2, center_weight: 10, depth_weight: 1,
         dims_weight: 1, heading_weight: 1, depth_map_weight: 1, focal_alpha: 0.25}
  matcher: {cost_class: 2, cost_box: 5, cost_giou: 2, cost_center: 10}
  decode: {topk: 50, threshold: 0.2}
data:
  root: data/kitti/training
  train_split: train
  val_split: val
  resolution: [1280, 384]
  classes: [Car, Pedestrian, Cyclist]
  batch_size: 16
  num_workers: 4
  filters: {min_depth: 2.0, max_depth: 65.0, max_truncation: 0.5, max_occlusion: 2, min_height: 25}
augment: {enabled: true, photometric: true, flip_prob: 0.5, crop_prob: 0.5, scale: 0.05, shift: 0.05}
optim: {lr: 0.0002, weight_decay: 0.0001, decay_rate: 0.1, decay_epochs: [125, 165], warmup_epochs: 0}   # MonoDETR lr_scheduler.warmup: False
trainer: {max_epochs: 195, precision: 32-true, log_every_n_steps: 10, check_val_every_n_epoch: 1}
eval: {iou_thresholds: [0.5, 0.3]}
