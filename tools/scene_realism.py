"""The realism figures of synthetic worlds against KITTI's object labels (issue 15), as markdown.

    OMP_NUM_THREADS=1 .venv/bin/python tools/scene_realism.py WORLD [WORLD ...]
        [--kitti ../shared/data/kitti_object_labels/label_2.tar.gz]

    OMP_NUM_THREADS=1 .venv/bin/python tools/scene_realism.py --seeds 0 1 2 3 [--resolution 621 188]
        [--stride 3] [--sequences 4] [--frames 60] [--density 1.0]

WORLD: folders written by ``plot-train synth``: the figures of their keyframes
(``object/training/label_2``) and of all their frames (``sequences/*/label_02.txt``).
``--seeds``: dense worlds of ``plot-train synth --seed S`` settings generated and rendered in
memory (nothing written), every ``--stride``-th frame of every sequence: a quick look (at 621 x
188, every 3rd frame, the shares land within ~2 points of the written full-resolution world's).
Figures and targets: :mod:`plot_train.data.synthetic.realism`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_KITTI = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "kitti_object_labels" / "label_2.tar.gz"


def _row(name: str, r: dict) -> str:
    occ = " / ".join(f"{v:.0f}" for v in r["car_occlusion"])
    return (f"| {name} | {r['frames']} | {r['cars']} | {occ} | {r['objects']:.1f} | {r['car_depth']:.1f} | "
            f"{r['pedestrians']} | {r['ped_height']:.1f} |")


def _seed_frames(seed: int, args) -> tuple[list, int]:
    """The labels of every ``args.stride``-th frame of the dense world ``plot-train synth --seed seed``
    would write with ``args``' resolution, sequences and frames."""
    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.realism import rendered_frames
    from plot_train.data.synthetic.world import generate_world
    from plot_train.data.synthetic.writer import sequence_seed

    cfg = WorldConfig(width=args.resolution[0], height=args.resolution[1], frames=args.frames, scene="dense",
                      density=args.density, threads=1)
    frames = []
    for i in range(args.sequences):
        frames += rendered_frames(generate_world(sequence_seed(seed, i), cfg), args.stride)
    return frames, cfg.height


def main() -> None:
    from plot_train.data.synthetic.realism import (
        kitti_label_frames,
        realism,
        within_targets,
        world_label_frames,
        world_sequence_frames,
    )

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("worlds", nargs="*", type=Path)
    p.add_argument("--kitti", type=Path, default=DEFAULT_KITTI)
    p.add_argument("--seeds", type=int, nargs="+", default=[], help="dense worlds rendered in memory (no WORLD needed)")
    p.add_argument("--resolution", type=int, nargs=2, default=(621, 188), metavar=("W", "H"))
    p.add_argument("--stride", type=int, default=3, help="with --seeds: every this many frames")
    p.add_argument("--sequences", type=int, default=4)
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--density", type=float, default=1.0)
    args = p.parse_args()
    if not args.worlds and not args.seeds:
        p.error("give WORLD folders or --seeds")
    kitti = realism(kitti_label_frames(args.kitti))
    print("| labels | keyframes | cars | car occlusion 0 / 1 / 2 / 3 % | objects / keyframe | car depth median m "
          "| pedestrians | pedestrian 2D height median px (375 rows) |")
    print("|---|---|---|---|---|---|---|---|")
    print(_row("KITTI object training", kitti))
    for w in args.worlds:
        for what, read in (("keyframes", world_label_frames), ("all frames", world_sequence_frames)):
            frames, rows = read(w)
            r = realism(frames, rows)
            print(_row(f"{w} ({what})", r))
            print(f"<!-- {w} ({what}): within targets {within_targets(r, kitti)} -->")
    for seed in args.seeds:
        r = realism(*_seed_frames(seed, args))
        missed = [k for k, v in within_targets(r, kitti).items() if not v]
        print(_row(f"seed {seed}, every {args.stride}th frame, {args.resolution[0]} x {args.resolution[1]}", r))
        print(f"<!-- seed {seed}: misses {missed or 'nothing'} -->")


if __name__ == "__main__":
    main()
