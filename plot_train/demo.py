"""``plot-train demo``: the whole mission on the built-in synthetic world, in one command.

1. synthesise a small driving world (Open3D ray casting; exact ground truth);
2. label it with PLOT: simulated segmenter and depth (``default`` preset, as bad as the real
   models), the real OpenCV DIS flow tracker;
3. train the small CPU detector on those labels (Lightning);
4. the standalone comparison: raw PLOT labels vs the trained detector on the validation frames.

Every number it prints is computed in that run. ``--quick`` runs a smaller world and a few epochs.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    parser.add_argument("--quick", action="store_true", help="a smaller world: a 1-3 minute smoke run (its detector has too little data to find much)")
    parser.add_argument("--config", default=None, help="demo YAML (default configs/demo.yaml)")
    parser.add_argument("--max-epochs", type=int, default=None, help="override the training epochs")


def default_config_path():
    from pathlib import Path

    return Path(__file__).resolve().parents[1] / "configs" / "demo.yaml"


def run(args: argparse.Namespace) -> int:
    import logging
    import time
    from pathlib import Path

    import yaml

    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world
    from plot_train.report import Report, markdown_table
    from plot_train.train.config import config_from_dict, replace
    from plot_train.train.experiment import run_standalone

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    t_start = time.perf_counter()
    path = Path(args.config) if args.config else default_config_path()
    if not path.is_file():
        raise SystemExit(f"plot-train demo: config not found: {path}")
    raw = yaml.safe_load(path.read_text()) or {}
    world_cfg = raw.pop("world", None)
    if not world_cfg or "full" not in world_cfg or "quick" not in world_cfg:
        raise SystemExit(f"{path}: the demo needs a world: section with full: and quick: entries")
    w = dict(world_cfg["quick" if args.quick else "full"])
    out = Path(args.out).resolve()
    world_dir = out / "world"
    raw.setdefault("data", {})["root"] = str(world_dir / "object" / "training")
    raw.setdefault("pseudo", {})["cache"] = str(out / "label_cache")
    cfg = config_from_dict(raw, where=str(path))
    epochs = args.max_epochs or (int(world_cfg.get("quick_epochs", 4)) if args.quick else None)
    if epochs:
        cfg = replace(cfg, "trainer", max_epochs=epochs, check_val_every_n_epoch=max(1, epochs))
    report = Report("plot-train demo" + (" (quick)" if args.quick else ""), out, config={**cfg.to_dict(), "world": dict(w)})

    print(f"[1/4] synthetic world -> {world_dir}")
    t0 = time.perf_counter()
    seed = int(w.pop("seed", 0))
    n_seq = int(w.pop("sequences"))
    done = world_dir / "world.json"
    # reuse only a finished world made with this very seed, sequence count and config (--quick and
    # the full demo share a seed but not a config)
    import json

    try:
        made = json.loads(done.read_text()) if done.is_file() else {}
    except ValueError:
        made = {}
    if (world_dir / "object" / "ImageSets" / "val.txt").is_file() and made.get("seed") == seed and \
            len(made.get("sequences") or {}) == n_seq and \
            made.get("config") == json.loads(json.dumps(WorldConfig(**w).to_dict())):
        print("      (already written: reusing it)")
    else:
        summary = write_world(world_dir, sequences=n_seq, seed=seed, config=WorldConfig(**w), log=None)
        obj = summary["object"]
        report.add("Synthetic world", markdown_table(
            ["sequences", "frames each", "resolution", "objects each", "keyframes", "train", "val"],
            [[n_seq, w["frames"], f"{w['width']}x{w['height']}", w["n_objects"], obj["keyframes"], obj["train"],
              obj["val"]]]))
    report.time("synthetic world", time.perf_counter() - t0)

    print("[2/4] PLOT labels (sim segmenter + depth, OpenCV flow tracker), [3/4] detector training, "
          "[4/4] raw labels vs trained detector on the validation frames")
    result = run_standalone(cfg, out, report=report)
    report.write()
    print()
    print(result["table"])
    print(f"\nreport: {out / 'report.md'}   BEV figure: {result['figure']}")
    print(f"demo finished in {time.perf_counter() - t_start:.0f} s")
    return 0
