"""The realism figures of synthetic worlds against KITTI's object labels (issue 15), as markdown.

    OMP_NUM_THREADS=1 .venv/bin/python tools/scene_realism.py WORLD [WORLD ...]
        [--kitti ../shared/data/kitti_object_labels/label_2.tar.gz]

WORLD: folders written by ``plot-train synth``: the figures of their keyframes
(``object/training/label_2``) and of all their frames (``sequences/*/label_02.txt``).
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


def main() -> None:
    from plot_train.data.synthetic.realism import (
        kitti_label_frames,
        realism,
        within_targets,
        world_label_frames,
        world_sequence_frames,
    )

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("worlds", nargs="+", type=Path)
    p.add_argument("--kitti", type=Path, default=DEFAULT_KITTI)
    args = p.parse_args()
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


if __name__ == "__main__":
    main()
