"""``plot-train ablate``: the paper's ablation tables on the fixed synthetic validation set.

    plot-train ablate --table NAME [--config FILE] [--out DIR] [--worlds DIR] [--preset NAME] [--quick]

NAME is one of frames, gom, noise, camera-motion, intrinsics, labelacc, standalone, or ``all``
(every table but standalone, which trains a detector through plot_train.train.experiment.run_standalone
on a world of its own, so it runs only when asked for by name). Each table
writes OUT/<name>.md (the paper's layout, cells "ours (paper)") and OUT/<name>.json; the
validation worlds are written once into --worlds (default OUT/worlds) and reused. --quick
uses the config's ``quick:`` settings (a smaller world: a minute or two per table).
Code: plot_train/ablation/.
"""

from __future__ import annotations

import argparse

TABLE_NAMES = ("frames", "gom", "standalone", "noise", "camera-motion", "intrinsics", "labelacc")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``plot-train ablate`` (cheap: no heavy imports)."""
    parser.add_argument("--table", required=True, nargs="+", choices=TABLE_NAMES + ("all",),
                        help="table(s) to build (paper file names: tab4_v2 = frames, ...); 'all' = every "
                             "table but standalone (it trains a detector)")
    parser.add_argument("--config", default=None, help="ablation YAML (default configs/ablation.yaml)")
    parser.add_argument("--out", default="runs/ablation", help="output folder (default runs/ablation)")
    parser.add_argument("--worlds", default=None, help="cache folder of the validation worlds (default OUT/worlds)")
    parser.add_argument("--preset", default=None, help="sim perception preset of every table but noise "
                        "(default: the config's, 'default'); e.g. clean to separate PLOT from perception noise")
    parser.add_argument("--quick", action="store_true", help="the config's quick: settings (small world)")


def run(args: argparse.Namespace) -> int:
    import os
    import sys
    from pathlib import Path

    os.environ.setdefault("OMP_NUM_THREADS", "2")
    from plot_train.ablation.config import load_config
    from plot_train.ablation.tables import Context, command_line, run_table

    try:
        cfg = load_config(args.config, quick=args.quick)
    except ValueError as exc:
        print(f"plot-train ablate: {exc}", file=sys.stderr)
        return 2
    if args.preset:
        import dataclasses

        from plot_train.ablation.config import validate

        cfg = dataclasses.replace(cfg, preset=args.preset)
        try:
            validate(cfg, "--preset")
        except ValueError as exc:
            print(f"plot-train ablate: {exc}", file=sys.stderr)
            return 2
    names = list(args.table)
    if "all" in names:
        names = [n for n in TABLE_NAMES if n != "standalone"]  # standalone trains a detector: ask for it
    out = Path(args.out)
    ctx = Context(config=cfg, out=out, worlds=Path(args.worlds) if args.worlds else out / "worlds",
                  command=command_line(), log=lambda s: print(s, flush=True))
    status = 0
    for name in names:
        try:
            doc = run_table(name, ctx)
        except NotImplementedError as exc:
            print(f"plot-train ablate: table {name}: {exc}", file=sys.stderr)
            status = 1
            continue
        print((out / f"{name}.md").read_text())
        print(f"wrote {out / (name + '.md')} and {name}.json ({doc['seconds']:.0f} s)\n", flush=True)
    return status
