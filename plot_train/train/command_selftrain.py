"""``plot-train selftrain``: self-training rounds on PLOT labels (see plot_train.train.selftrain)."""

from __future__ import annotations

import argparse

from plot_train.train.arguments import add_override_arguments, add_seed_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="training YAML with a pseudo: section")
    parser.add_argument("--rounds", type=int, default=2, help="rounds R (round 0 trains on PLOT labels alone)")
    parser.add_argument("--out", default="runs/selftrain")
    add_override_arguments(parser, helps={"--data": "KITTI object folder of a synthetic world",
                                          "--max-epochs": "epochs of round 0 (trainer.max_epochs)"})
    parser.add_argument("--round-epochs", type=int, default=None, help="epochs of each later round (default: same)")
    parser.add_argument("--add-score", type=float, default=0.6)
    parser.add_argument("--refine-score", type=float, default=0.5)
    parser.add_argument("--match-distance", type=float, default=2.0)
    parser.add_argument("--agree-distance", type=float, default=1.5)
    add_seed_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from plot_train.train.arguments import apply_overrides
    from plot_train.train.config import load_config
    from plot_train.train.console import configure_logging
    from plot_train.train.selftrain import MergeRule, run_selftrain

    if args.rounds < 1:
        raise SystemExit("plot-train selftrain: --rounds must be >= 1")
    configure_logging()
    cfg = apply_overrides(load_config(args.config), args)
    rule = MergeRule(add_score=args.add_score, refine_score=args.refine_score, match_distance=args.match_distance,
                     agree_distance=args.agree_distance)
    result = run_selftrain(cfg, Path(args.out), args.rounds, rule=rule, round_epochs=args.round_epochs,
                           seeds=args.seeds, json_path=args.json)
    print(result["table"])
    print(f"\nreport: {Path(args.out) / 'report.md'}")
    return 0
