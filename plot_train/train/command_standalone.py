"""``plot-train standalone``: raw PLOT labels of the validation frames used as a detector vs the
detector trained on PLOT labels, on the same frames (the paper's Tab. 5, top rows, and its BEV
figure of ground truth, raw labels and predictions)."""

from __future__ import annotations

import argparse

from plot_train.train.arguments import add_override_arguments, add_seed_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="training YAML with a pseudo: section (configs/demo.yaml, ...)")
    parser.add_argument("--out", default="runs/standalone", help="output folder: report.md, tables, figures")
    parser.add_argument("--ckpt", default=None, help="a trained checkpoint; without it the detector is trained first")
    add_override_arguments(parser, helps={"--data": "KITTI object folder of a synthetic world (WORLD/object/training)"})
    parser.add_argument("--classes", nargs="+", default=None, help="classes in the table (default: the config's)")
    add_seed_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from plot_train.train.arguments import apply_overrides
    from plot_train.train.config import load_config
    from plot_train.train.console import configure_logging
    from plot_train.train.experiment import run_standalone

    configure_logging()
    cfg = apply_overrides(load_config(args.config), args)
    result = run_standalone(cfg, Path(args.out), ckpt=args.ckpt, classes=tuple(args.classes) if args.classes else None,
                            seeds=args.seeds, json_path=args.json)
    print(result["table"])
    print(f"\nreport: {Path(args.out) / 'report.md'}")
    return 0
