"""``plot-train synth``: write a synthetic driving world in the KITTI raw / tracking and object layouts.

    plot-train synth --out DIR --sequences N --frames T --seed S [--resolution W H] [--density X]
    plot-train synth --out DIR --scene classic ... [--objects K]      (the world before issue 15)
    plot-train synth --out DIR --replay-kitti-tracking KITTI/tracking/training --sequence 0001 [0004 ...]

The same arguments give byte-identical files. The layout is documented in
:mod:`plot_train.data.synthetic.writer`.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="output folder: new, empty, or an earlier synthetic world (replaced)")
    parser.add_argument("--sequences", type=int, default=4, help="number of sequences (default 4)")
    parser.add_argument("--frames", type=int, default=None,
                        help="frames per sequence at 10 Hz (default 60; with --replay-kitti-tracking: all)")
    parser.add_argument("--seed", type=int, default=0, help="world seed (default 0)")
    parser.add_argument("--resolution", type=int, nargs=2, metavar=("W", "H"), default=(1242, 375),
                        help="image size in pixels; intrinsics are KITTI's scaled to it (default 1242 375)")
    parser.add_argument("--scene", choices=["dense", "classic"], default="dense",
                        help="dense: KITTI-like traffic (parked rows, queues, crossing traffic, pedestrians at "
                             "KITTI's distances; default); classic: --objects agents anywhere along the road "
                             "(the world of the demo and of the benchmarks before issue 15)")
    parser.add_argument("--objects", type=int, default=None, help="classic scene: objects per sequence (default 14)")
    parser.add_argument("--density", type=float, default=1.0,
                        help="dense scene: multiplies every count of objects (default 1.0)")
    parser.add_argument("--keyframe-stride", type=int, default=10,
                        help="object-layout keyframe every this many frames (default 10)")
    parser.add_argument("--threads", type=int, default=0, help="ray-casting threads, 0 = automatic")
    parser.add_argument("--replay-kitti-tracking", metavar="DIR", default=None,
                        help="replay real traffic: a KITTI tracking training folder (label_02/, oxts/, calib/)")
    parser.add_argument("--sequence", nargs="+", default=None, metavar="NNNN",
                        help="the KITTI tracking sequence(s) to replay (with --replay-kitti-tracking)")


def run(args: argparse.Namespace) -> int:
    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world

    if args.sequences < 1:
        raise SystemExit("plot-train synth: --sequences must be >= 1")
    replay = None
    if args.replay_kitti_tracking or args.sequence:
        if not (args.replay_kitti_tracking and args.sequence):
            raise SystemExit("plot-train synth: --replay-kitti-tracking DIR and --sequence NNNN go together")
        replay = (args.replay_kitti_tracking, [s.zfill(4) for s in args.sequence])
    frames = args.frames if args.frames is not None else 60
    if args.scene == "dense" and args.objects is not None:
        raise SystemExit("plot-train synth: --objects sets the classic scene's count; the dense scene's is "
                         "--density (or pass --scene classic)")
    if args.scene == "classic" and args.density != 1.0:
        raise SystemExit("plot-train synth: --density is the dense scene's; the classic scene's count is --objects")
    cfg = WorldConfig(width=args.resolution[0], height=args.resolution[1], frames=frames,
                      n_objects=14 if args.objects is None else args.objects, keyframe_stride=args.keyframe_stride,
                      threads=args.threads, scene=args.scene, density=args.density)
    try:
        write_world(args.out, sequences=args.sequences, seed=args.seed, config=cfg, replay=replay,
                    replay_frames=args.frames)
    except (FileExistsError, FileNotFoundError) as exc:
        print(f"plot-train synth: {exc}")
        return 2
    return 0
