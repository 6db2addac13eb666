"""``plot-train train``: train the detector on ground truth (``--pseudo gt``), on KITTI label files
in a folder (``--pseudo DIR``) or on PLOT labels made on the fly (``--pseudo plot``)."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="training YAML (configs/monodetr_kitti.yaml, ...)")
    parser.add_argument("--pseudo", default="gt",
                        help="label source: 'gt' (label_2), 'plot' (PLOT labels), or a folder of KITTI label files")
    parser.add_argument("--data", default=None, help="KITTI object folder (image_2, calib, label_2); overrides data.root")
    parser.add_argument("--out", default="runs/train", help="output folder: checkpoints, logs, config")
    parser.add_argument("--max-epochs", type=int, default=None)
    parser.add_argument("--batch-size", type=int, default=None)
    parser.add_argument("--num-workers", type=int, default=None)
    parser.add_argument("--train-split", default=None)
    parser.add_argument("--val-split", default=None)
    parser.add_argument("--devices", default=None, help="Trainer devices (e.g. 1, 4, auto)")
    parser.add_argument("--num-nodes", type=int, default=None)
    parser.add_argument("--strategy", default=None, help="Trainer strategy (auto, ddp, ...)")
    parser.add_argument("--precision", default=None, help="Trainer precision (32-true, 16-mixed, bf16-mixed)")
    parser.add_argument("--accelerator", default=None, help="Trainer accelerator (cpu, gpu, auto)")
    parser.add_argument("--resume", default=None, metavar="CKPT", help="resume from this Lightning checkpoint")
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--limit-train-batches", type=float, default=None, help="Trainer limit (debugging)")


def _devices(v: str):
    try:
        return int(v)
    except (TypeError, ValueError):
        return v


def label_source_for(pseudo: str, cfg, data_root: str, split: str):
    """The training label source for ``--pseudo`` (None = label_2)."""
    from pathlib import Path

    from plot_train.train.kitti_dataset import label_dir_source

    if pseudo == "gt":
        return None
    if pseudo == "plot":
        try:
            from plot_train.pseudo import build_label_source
        except ImportError as e:
            raise SystemExit(f"--pseudo plot needs plot_train.pseudo.build_label_source, which is not available: {e}") from e
        return build_label_source(cfg, data_root, split)
    p = Path(pseudo)
    if (p / "label_2").is_dir():
        p = p / "label_2"
    if not p.is_dir():
        raise SystemExit(f"--pseudo: expected 'gt', 'plot' or a folder of KITTI label files, got {pseudo!r}")
    return label_dir_source(p)


def build_trainer(cfg, out_dir, *, callbacks_extra=(), progress: bool = True):
    """The Trainer with checkpoints, CSV (+ TensorBoard when installed) logs.

    Checkpoints in ``out_dir/checkpoints``: ``last.ckpt`` (the weights at the end of the latest
    epoch; resume from it) and ``best-epoch=N.ckpt`` (the best validation AP_3D of the first
    class at the first IoU threshold, Moderate). ``trainer.checkpoint_callback`` is the best one;
    ``latest_checkpoint(trainer)`` gives the last one.
    """
    import importlib.util

    import lightning as L
    from lightning.pytorch.callbacks import LearningRateMonitor, ModelCheckpoint
    from lightning.pytorch.loggers import CSVLogger

    from plot_train.train.callbacks import KittiAPCallback, SetEpochCallback

    t = cfg.trainer
    loggers = [CSVLogger(str(out_dir), name="logs")]
    if importlib.util.find_spec("tensorboard") or importlib.util.find_spec("tensorboardX"):
        from lightning.pytorch.loggers import TensorBoardLogger

        loggers.append(TensorBoardLogger(str(out_dir), name="tb"))
    monitor = f"val/AP3d_R40/{cfg.data.classes[0]}/{cfg.eval.iou_thresholds[0]}/moderate"
    best = ModelCheckpoint(dirpath=str(out_dir / "checkpoints"), monitor=monitor, mode="max", save_top_k=1,
                           filename="best-{epoch}")
    # Not ``save_last=True`` on ``best``: Lightning (2.6, model_checkpoint.py on_validation_end) writes
    # last.ckpt only when a top-k checkpoint was saved in the same step, so with a monitor it is the
    # best epoch, not the last one. This callback writes the latest weights at every epoch's end.
    latest = ModelCheckpoint(dirpath=str(out_dir / "checkpoints"), monitor=None, save_top_k=1, filename="last",
                             every_n_epochs=1, save_on_train_epoch_end=True, enable_version_counter=False)
    callbacks = [SetEpochCallback(), KittiAPCallback(classes=cfg.data.classes, iou_thresholds=cfg.eval.iou_thresholds),
                 best, latest, LearningRateMonitor(logging_interval="epoch"), *callbacks_extra]
    return L.Trainer(max_epochs=t.max_epochs, precision=t.precision, accelerator=t.accelerator,
                     devices=_devices(t.devices), num_nodes=t.num_nodes, strategy=t.strategy,
                     log_every_n_steps=t.log_every_n_steps, check_val_every_n_epoch=t.check_val_every_n_epoch,
                     default_root_dir=str(out_dir), logger=loggers, callbacks=callbacks,
                     gradient_clip_val=cfg.optim.grad_clip, enable_progress_bar=progress)


def latest_checkpoint(trainer) -> str:
    """Path of the last-epoch checkpoint written by ``build_trainer``'s trainer ('' before any)."""
    for cb in trainer.checkpoint_callbacks:
        if cb.monitor is None:
            return cb.best_model_path  # without a monitor the "best" is the latest one saved
    return ""


def build_module(cfg):
    from plot_train.train.lightning_module import MonoDETRModule

    o = cfg.optim
    return MonoDETRModule(model_config=cfg.model, classes=cfg.data.classes, lr=o.lr, weight_decay=o.weight_decay,
                          decay_rate=o.decay_rate, decay_epochs=o.decay_epochs)


def run(args: argparse.Namespace) -> int:
    import logging
    from pathlib import Path

    import lightning as L
    import yaml

    from plot_train.data.atomic import atomic_write_text
    from plot_train.train.config import load_config, replace
    from plot_train.train.datamodule import KittiDataModule

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    cfg = load_config(args.config)
    cfg = replace(cfg, "data", root=args.data, batch_size=args.batch_size, num_workers=args.num_workers,
                  train_split=args.train_split, val_split=args.val_split)
    cfg = replace(cfg, "trainer", max_epochs=args.max_epochs, devices=args.devices, num_nodes=args.num_nodes,
                  strategy=args.strategy, precision=args.precision, accelerator=args.accelerator)
    if args.seed is not None:
        import dataclasses

        cfg = dataclasses.replace(cfg, seed=args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "config.yaml", yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    L.seed_everything(cfg.seed, workers=True)
    source = label_source_for(args.pseudo, cfg, cfg.data.root, cfg.data.train_split)
    dm = KittiDataModule(cfg=cfg, train_label_source=source)
    module = build_module(cfg)
    trainer = build_trainer(cfg, out)
    if args.limit_train_batches is not None:
        trainer.limit_train_batches = args.limit_train_batches
    import time

    t0 = time.perf_counter()
    trainer.fit(module, datamodule=dm, ckpt_path=args.resume)
    seconds = time.perf_counter() - t0
    if trainer.is_global_zero:
        from plot_train.train.callbacks import KittiAPCallback
        from plot_train.train.train_report import write_train_report

        ap_cb = next((c for c in trainer.callbacks if isinstance(c, KittiAPCallback)), None)
        # the best validated checkpoint; the last one where no validation ran
        best = trainer.checkpoint_callback.best_model_path or latest_checkpoint(trainer)
        counts = None
        if getattr(source, "cache", None) is not None:
            s = source.cache.stats
            counts = {"cache hits": s.hits, "windows labeled": s.misses, "torn entries redone": s.torn}
        report = write_train_report(out, cfg.to_dict(), pseudo=args.pseudo, seconds=seconds,
                                    ap=ap_cb.last if ap_cb else None, checkpoint=best or None, label_counts=counts)
        print(f"checkpoints in {out / 'checkpoints'}; report: {report}")
    return 0
