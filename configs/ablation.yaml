# The fixed synthetic validation set of `plot-train ablate` (plot_train/ablation/config.py), "as hard
# as the road" (issue 15): procedural worlds of the dense scene (KITTI-like traffic, the default of
# `plot-train synth`) beside worlds replaying real KITTI tracking traffic. Every table labels the same
# sequences; nothing here is tuned per table. The bench before issue 15: configs/ablation_classic.yaml.
# The set, how the replays were chosen and what it costs: docs/bench/ablation_bench.md.
world:
  scene: dense                  # procedural worlds: KITTI-like traffic (synthetic/dense.py)
  seeds: [101, 202]             # one world folder per seed (independent scenes)
  sequences_per_seed: 1
  frames: 42                    # two 21-frame windows per sequence
  width: 621                    # half KITTI resolution (KITTI K scaled); AP difficulty uses
  height: 188                   # 2D heights rescaled to 375 rows (see bench_set.py)
  density: 1.0                  # dense scene: multiplies every count of objects
  n_objects: 14                 # classic scene only (unused here)
  replay:                       # worlds replaying KITTI tracking (synthetic/replay.py), same size as above
    tracking_dir: ../shared/data/kitti_tracking/training   # relative to the repository root
    sequences: ['0001', '0011', '0020']   # quoted: YAML reads 0011 as octal 9
    frames: 42                  # frames 0-41 of each
    seed: 700                   # colours / scenery; perception noise seed = perception_seed + 700 + NNNN
window: 21                      # frames per window: the keyframe and its "+20" neighbours (Tab. 4)
frames_windows: [1, 3, 9, 21]   # Tab. 4 rows: 1 / +2 / +8 / +20 adjacent frames
perception_seed: 0
preset: default                 # sim perception preset of every table but noise (rows set their own):
                                # the monocular-like one (issue 15)
classes: [Car, Pedestrian]      # evaluated (tables show Car, as the paper)
focal_errors: [0.0, 0.05, 0.10] # Tab. A5: relative error of fx, fy handed to PLOT
timing:                         # Tab. 4 time column: one classic sequence per object count
  objects: [10, 20]
  frames: 21
  seed: 505
quick:                          # --quick: merged over the keys above
  world: {seeds: [101], frames: 21, width: 414, height: 125, replay: {sequences: ['0011'], frames: 21}}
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
