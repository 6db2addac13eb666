"""``plot-train train``: train the detector on ground truth (``--pseudo gt``), on KITTI label files
in a folder (``--pseudo DIR``) or on PLOT labels made on the fly (``--pseudo plot``)."""

from __future__ import annotations

import argparse

from plot_train.train.arguments import add_override_arguments, batch_limit


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="training YAML (configs/monodetr_kitti.yaml, ...)")
    parser.add_argument("--pseudo", default="gt",
                        help="label source: 'gt' (label_2), 'plot' (PLOT labels), or a folder of KITTI label files")
    parser.add_argument("--out", default="runs/train", help="output folder: checkpoints, logs, config")
    add_override_arguments(parser)
    parser.add_argument("--resume", default=None, metavar="CKPT", help="resume from this Lightning checkpoint")
    parser.add_argument("--limit-train-batches", type=batch_limit, default=None,
                        help="train on this many batches (an int) or this share of them (a fraction) per epoch; debugging")


def label_source_for(pseudo: str, cfg, data_root: str, split: str):
    """The training label source for ``--pseudo`` (None = label_2)."""
    from pathlib import Path

    from plot_train.train.kitti_dataset import label_dir_source

    if pseudo == "gt":
        return None
    if pseudo == "plot":
        from plot_train.pseudo import build_label_source

        return build_label_source(cfg, data_root, split, pseudo=cfg.pseudo.to_dict())
    p = Path(pseudo)
    if (p / "label_2").is_dir():
        p = p / "label_2"
    if not p.is_dir():
        raise SystemExit(f"--pseudo: expected 'gt', 'plot' or a folder of KITTI label files, got {pseudo!r}")
    return label_dir_source(p)


def _label_counts(source) -> dict[str, int] | None:
    if getattr(source, "cache", None) is None:
        return None
    s = source.cache.stats
    return {"cache hits": s.hits, "windows labeled": s.misses, "torn entries redone": s.torn}


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    import yaml

    from plot_train.data.atomic import atomic_write_text
    from plot_train.train.arguments import apply_overrides
    from plot_train.train.config import load_config
    from plot_train.train.console import configure_logging
    from plot_train.train.runner import fit
    from plot_train.train.train_report import write_train_report

    configure_logging()
    cfg = apply_overrides(load_config(args.config), args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "config.yaml", yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    source = label_source_for(args.pseudo, cfg, cfg.data.root, cfg.data.train_split)
    result = fit(cfg, out, train_label_source=source, resume=args.resume,
                 limit_train_batches=args.limit_train_batches)
    if result.is_global_zero:
        # the best validated checkpoint; the last one where no validation ran
        best = result.best_checkpoint or result.last_checkpoint
        report = write_train_report(out, cfg.to_dict(), pseudo=args.pseudo, seconds=result.seconds,
                                    ap=result.val_ap or None, checkpoint=str(best) if best else None,
                                    label_counts=_label_counts(source))
        print(f"checkpoints in {out / 'checkpoints'}; report: {report}")
    return 0
