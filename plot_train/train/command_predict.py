"""``plot-train predict``: KITTI label files (16 columns, with score) of a trained detector."""

from __future__ import annotations

import argparse

from plot_train.train.arguments import add_override_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ckpt", required=True, help="Lightning checkpoint of plot-train train")
    parser.add_argument("--out", required=True, help="output folder; labels go to OUT/data/<id>.txt")
    parser.add_argument("--split", default="val", help="split file name, or 'all'")
    parser.add_argument("--config", default=None, help="training YAML (default: the one saved next to the ckpt's run)")
    add_override_arguments(parser, flags=("--data", "--batch-size", "--accelerator", "--devices"), required=("--data",),
                           defaults={"--batch-size": 4, "--accelerator": "auto", "--devices": "1"},
                           helps={"--data": "KITTI object folder (image_2, calib)"})


def _config_for(args: argparse.Namespace, module):
    """The config to predict with: ``--config``, else the run's saved one (for its input resolution),
    else the defaults; always with the checkpoint's model and classes, then the flags."""
    from pathlib import Path

    from plot_train.train.arguments import apply_overrides
    from plot_train.train.config import TrainConfig, load_config, replace
    from plot_train.train.runner import with_model_of

    cfg = load_config(args.config) if args.config else TrainConfig()
    if not args.config:  # fall back to the run's saved config for the input resolution
        saved = Path(args.ckpt).resolve().parent.parent / "config.yaml"
        if saved.is_file():
            cfg = replace(cfg, "data", resolution=load_config(saved).data.resolution)
    return apply_overrides(with_model_of(cfg, module), args)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from plot_train.data.kitti.labels import write_label_file
    from plot_train.train.build import parse_devices
    from plot_train.train.console import configure_logging
    from plot_train.train.runner import load_module, predict

    configure_logging()
    module = load_module(args.ckpt)
    cfg = _config_for(args, module)
    predictions = predict(module, cfg, args.split, accelerator=cfg.trainer.accelerator,
                          devices=parse_devices(cfg.trainer.devices))
    out = Path(args.out) / "data"
    out.mkdir(parents=True, exist_ok=True)
    for fid, objects in predictions.items():
        write_label_file(out / f"{fid}.txt", objects)
    print(f"wrote {len(predictions)} label files to {out}")
    return 0
