"""``plot-train synth``: write a synthetic driving world in the KITTI raw / tracking and object layouts.

    plot-train synth --out DIR --sequences N --frames T --seed S [--resolution W H] [--objects K]

The same arguments give byte-identical files. The layout is documented in
:mod:`plot_train.data.synthetic.writer`.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="output folder (created; existing files are overwritten)")
    parser.add_argument("--sequences", type=int, default=4, help="number of sequences (default 4)")
    parser.add_argument("--frames", type=int, default=60, help="frames per sequence at 10 Hz (default 60)")
    parser.add_argument("--seed", type=int, default=0, help="world seed (default 0)")
    parser.add_argument("--resolution", type=int, nargs=2, metavar=("W", "H"), default=(1242, 375),
                        help="image size in pixels; intrinsics are KITTI's scaled to it (default 1242 375)")
    parser.add_argument("--objects", type=int, default=14, help="objects per sequence (default 14)")
    parser.add_argument("--keyframe-stride", type=int, default=10,
                        help="object-layout keyframe every this many frames (default 10)")
    parser.add_argument("--threads", type=int, default=0, help="ray-casting threads, 0 = automatic")


def run(args: argparse.Namespace) -> int:
    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world

    if args.sequences < 1:
        raise SystemExit("plot-train synth: --sequences must be >= 1")
    cfg = WorldConfig(width=args.resolution[0], height=args.resolution[1], frames=args.frames,
                      n_objects=args.objects, keyframe_stride=args.keyframe_stride, threads=args.threads)
    write_world(args.out, sequences=args.sequences, seed=args.seed, config=cfg)
    return 0
