"""``plot-train demo``: the whole mission on the built-in synthetic world, in one command.

1. synthesise a small driving world (Open3D ray casting; exact ground truth);
2. label it with PLOT: simulated segmenter and depth (``default`` preset, as bad as the real
   models), the real OpenCV DIS flow tracker;
3. train the small CPU detector on those labels (Lightning);
4. the standalone comparison: raw PLOT labels vs the trained detector on the validation frames,
   and the verdict: does the detector beat its raw labels at AP_3D@0.5 Moderate (Car, R40)?

Every number it prints is computed in that run, the verdict too (from the two APs, never assumed).
``--quick`` runs a smaller world and a few epochs. The spread over seeds: docs/RESULTS.md.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    parser.add_argument("--quick", action="store_true", help="a smaller world: a 1-3 minute smoke run (its detector has too little data to find much)")
    parser.add_argument("--config", default=None, help="demo YAML (default configs/demo.yaml)")
    parser.add_argument("--max-epochs", type=int, default=None, help="override the training epochs")
    parser.add_argument("--seed", type=int, default=None,
                        help="the detector's seed (initialisation and data order; the labels stay the same)")


def default_config_path():
    from pathlib import Path

    return Path(__file__).resolve().parents[1] / "configs" / "demo.yaml"


def _demo_config(args: argparse.Namespace, out):
    """The demo's training config (data and label cache inside ``out``, ``--quick`` epochs) and the
    world it writes."""
    from pathlib import Path

    from plot_train.train.config import load_config, replace

    path = Path(args.config) if args.config else default_config_path()
    if not path.is_file():
        raise SystemExit(f"plot-train demo: config not found: {path}")
    cfg = load_config(path)
    if cfg.world is None:
        raise SystemExit(f"{path}: the demo needs a world: section with full: and quick: entries")
    world = cfg.world.quick if args.quick else cfg.world.full
    cfg = replace(cfg, "data", root=str(out / "world" / "object" / "training"))
    cfg = replace(cfg, "pseudo", cache=str(out / "label_cache"))
    if args.seed is not None:
        import dataclasses

        cfg = dataclasses.replace(cfg, seed=int(args.seed))
    epochs = args.max_epochs or (cfg.world.quick_epochs if args.quick else None)
    if epochs:
        cfg = replace(cfg, "trainer", max_epochs=epochs, check_val_every_n_epoch=max(1, epochs))
    return cfg, world


def _write_world(world_dir, world, report) -> None:
    """Write ``world`` to ``world_dir`` unless a finished world made with this very seed, sequence
    count and config is there (--quick and the full demo share a seed but not a config)."""
    import json

    from plot_train.data.synthetic.writer import write_world
    from plot_train.report import markdown_table

    done = world_dir / "world.json"
    try:
        made = json.loads(done.read_text()) if done.is_file() else {}
    except ValueError:
        made = {}
    if (world_dir / "object" / "ImageSets" / "val.txt").is_file() and made.get("seed") == world.seed and \
            len(made.get("sequences") or {}) == world.sequences and \
            made.get("config") == json.loads(json.dumps(world.config.to_dict())):
        print("      (already written: reusing it)")
        return
    summary = write_world(world_dir, sequences=world.sequences, seed=world.seed, config=world.config, log=None)
    obj, w = summary["object"], world.config
    report.add("Synthetic world", markdown_table(
        ["sequences", "frames each", "resolution", "objects each", "keyframes", "train", "val"],
        [[world.sequences, w.frames, f"{w.width}x{w.height}", w.n_objects, obj["keyframes"], obj["train"],
          obj["val"]]]))


def verdict(numbers: dict) -> str:
    """One sentence computed from the standalone JSON: trained vs raw Car AP_3D Moderate at 0.5
    (the claim) and 0.3."""
    from plot_train.train.standalone import beats_raw

    parts = []
    for iou in ("0.5", "0.3"):
        v = beats_raw(numbers, "Car", iou)
        if v["raw"] is None or v["trained"] is None:
            parts.append(f"AP_3D@{iou} Mod.: not measured")
            continue
        word = "beats" if v["beats"] else "does NOT beat"
        parts.append(f"AP_3D@{iou} Mod. {v['trained']:.2f} vs raw {v['raw']:.2f}: the detector {word} its raw labels")
    return "verdict (Car, R40): " + "; ".join(parts)


def run(args: argparse.Namespace) -> int:
    import logging
    import time
    from pathlib import Path

    from plot_train.report import Report
    from plot_train.train.console import configure_logging
    from plot_train.train.experiment import run_standalone

    configure_logging(logging.WARNING)
    t_start = time.perf_counter()
    out = Path(args.out).resolve()
    cfg, world = _demo_config(args, out)
    report = Report("plot-train demo" + (" (quick)" if args.quick else ""), out,
                    config={**cfg.to_dict(), "world": world.to_dict()})

    world_dir = out / "world"
    print(f"[1/4] synthetic world -> {world_dir}")
    t0 = time.perf_counter()
    _write_world(world_dir, world, report)
    report.time("synthetic world", time.perf_counter() - t0)

    print("[2/4] PLOT labels (sim segmenter + depth, OpenCV flow tracker), [3/4] detector training, "
          "[4/4] raw labels vs trained detector on the validation frames")
    result = run_standalone(cfg, out, report=report)
    line = verdict(result["numbers"])
    report.add("Verdict", line + "\n\nThe spread of this comparison over seeds and thread counts: "
               "docs/RESULTS.md, section 'The demo over seeds'.")
    report.write()
    print()
    print(result["table"])
    print()
    print(line)
    print(f"\nreport: {out / 'report.md'}   BEV figure: {result['figure']}")
    print(f"demo finished in {time.perf_counter() - t_start:.0f} s")
    return 0
