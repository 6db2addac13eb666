"""``plot-train predict``: KITTI label files (16 columns, with score) of a trained detector."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ckpt", required=True, help="Lightning checkpoint of plot-train train")
    parser.add_argument("--data", required=True, help="KITTI object folder (image_2, calib)")
    parser.add_argument("--out", required=True, help="output folder; labels go to OUT/data/<id>.txt")
    parser.add_argument("--split", default="val", help="split file name, or 'all'")
    parser.add_argument("--config", default=None, help="training YAML (default: the one saved next to the ckpt's run)")
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--accelerator", default="auto")
    parser.add_argument("--devices", default="1")


def run(args: argparse.Namespace) -> int:
    import dataclasses
    from pathlib import Path

    from plot_train.data.kitti.labels import write_label_file
    from plot_train.train.command_train import _devices
    from plot_train.train.config import TrainConfig, load_config, replace
    from plot_train.train.runner import load_module, predict

    module = load_module(args.ckpt)
    cfg = load_config(args.config) if args.config else TrainConfig()
    cfg = dataclasses.replace(cfg, model=module.hparams.model_config)
    res = cfg.data.resolution
    if not args.config:  # fall back to the run's saved config for the input resolution
        saved = Path(args.ckpt).resolve().parent.parent / "config.yaml"
        if saved.is_file():
            res = load_config(saved).data.resolution
    cfg = replace(cfg, "data", resolution=res, classes=tuple(module.classes))
    predictions = predict(module, cfg, args.split, root=args.data, batch_size=args.batch_size,
                          accelerator=args.accelerator, devices=_devices(args.devices))
    out = Path(args.out) / "data"
    out.mkdir(parents=True, exist_ok=True)
    for fid, objects in predictions.items():
        write_label_file(out / f"{fid}.txt", objects)
    print(f"wrote {len(predictions)} label files to {out}")
    return 0
