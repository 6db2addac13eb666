# The classic ablation bench: the validation set of every table in docs/RESULTS.md before issue 15
# (procedural classic worlds, 5 % occluded cars, sim preset classic). Reproduce those tables with
#     plot-train ablate --table all --config configs/ablation_classic.yaml --out runs/ablation_classic
# The bench of today is configs/ablation.yaml (dense worlds + replayed KITTI traffic).
world:
  scene: classic                # n_objects agents anywhere along the road (the world before issue 15)
  seeds: [101, 202, 303, 404]   # one world folder per seed (independent scenes)
  sequences_per_seed: 1
  frames: 42                    # two 21-frame windows per sequence
  width: 621                    # half KITTI resolution (KITTI K scaled); AP difficulty uses
  height: 188                   # 2D heights rescaled to 375 rows (see bench_set.py)
  n_objects: 14
window: 21                      # frames per window: the keyframe and its "+20" neighbours (Tab. 4)
frames_windows: [1, 3, 9, 21]   # Tab. 4 rows: 1 / +2 / +8 / +20 adjacent frames
perception_seed: 0
preset: classic                 # sim perception preset of every table but noise (rows set their own);
                                # the tables in RESULTS.md before issue 15 were taken with it
classes: [Car, Pedestrian]      # evaluated (tables show Car, as the paper)
focal_errors: [0.0, 0.05, 0.10] # Tab. A5: relative error of fx, fy handed to PLOT
timing:                         # Tab. 4 time column: one sequence per object count
  objects: [10, 20]
  frames: 21
  seed: 505
quick:                          # --quick: merged over the keys above
  world: {seeds: [101], frames: 21, width: 414, height: 125, n_objects: 10}
  window: 10
  frames_windows: [1, 3, 10]
  timing: {objects: [10, 20], frames: 10}
  standalone: {sequences: 4, frames: 21, max_epochs: 2}
standalone:                     # Tab. 5 top: raw labels vs trained detector (plot_train.train.experiment)
  seed: 606
  sequences: 12                 # val = 3 whole sequences (val_fraction 0.25)
  frames: 42                    # keyframes at 10, 20, 30
  config: configs/monodetr_small.yaml
  max_epochs: 15
