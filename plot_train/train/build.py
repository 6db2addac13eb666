"""The training objects built from a :class:`~plot_train.train.config.TrainConfig`, in one place.

``build_module`` (the LightningModule), ``build_datamodule`` (train / val / predict data sets),
``build_trainer`` (checkpoints, logs, progress) and ``build_predict_trainer``. Library code and
every command build through these; none of them reads a command-line namespace.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

from plot_train.train.config import TrainConfig, plain_values


def parse_devices(value: int | str) -> int | str:
    """Lightning's ``devices`` from a config or flag string: ``"2"`` -> 2 (a count); anything else
    (``"auto"``, ``"0,1"``, ``-1`` as ``"-1"`` -> -1) as Lightning reads it."""
    try:
        return int(value)
    except (TypeError, ValueError):
        return value


def monitor_key(cfg: TrainConfig) -> str:
    """The logged metric that picks the best checkpoint: validation AP_3D (R40, %) of the first
    class at the first IoU threshold, Moderate."""
    return f"val/AP3d_R40/{cfg.data.classes[0]}/{cfg.eval.iou_thresholds[0]}/moderate"


def build_module(cfg: TrainConfig):
    """The :class:`~plot_train.train.lightning_module.MonoDETRModule` of ``cfg`` (model, classes,
    optimiser, speed switches)."""
    from plot_train.train.lightning_module import MonoDETRModule

    o = cfg.optim
    # a plain dict, not the dataclass: it is what the checkpoint's hyper-parameters keep
    return MonoDETRModule(model_config=plain_values(cfg.model.to_dict()), classes=cfg.data.classes, lr=o.lr,
                          weight_decay=o.weight_decay, decay_rate=o.decay_rate, decay_epochs=o.decay_epochs,
                          channels_last=cfg.speed.channels_last, fused_optimizer=cfg.speed.fused_optimizer,
                          decay_norms=o.decay_norms, warmup_epochs=o.warmup_epochs,
                          warmup_init_lr=o.warmup_init_lr)


def build_datamodule(cfg: TrainConfig, *, train_label_source=None, predict_frames: str | Sequence[str] | None = None):
    """The :class:`~plot_train.train.datamodule.KittiDataModule` of ``cfg``.

    ``train_label_source``: frame id -> objects for training (None = ``label_2``); validation always
    reads ``label_2``. ``predict_frames``: a split name or a list of frame ids to predict on (None =
    the validation split).
    """
    from plot_train.train.datamodule import KittiDataModule

    return KittiDataModule(cfg=cfg, train_label_source=train_label_source, predict_frames=predict_frames)


def latest_checkpoint(trainer) -> str:
    """Path of the last-epoch checkpoint written by ``build_trainer``'s trainer ('' before any)."""
    for cb in trainer.checkpoint_callbacks:
        if cb.monitor is None:
            return cb.best_model_path  # without a monitor the "best" is the latest one saved
    return ""


def _loggers(out_dir: Path) -> list:
    import importlib.util

    from lightning.pytorch.loggers import CSVLogger

    loggers = [CSVLogger(str(out_dir), name="logs")]
    if importlib.util.find_spec("tensorboard") or importlib.util.find_spec("tensorboardX"):
        from lightning.pytorch.loggers import TensorBoardLogger

        loggers.append(TensorBoardLogger(str(out_dir), name="tb"))
    return loggers


def _callbacks(cfg: TrainConfig, out_dir: Path, bar: bool) -> list:
    from lightning.pytorch.callbacks import LearningRateMonitor, ModelCheckpoint

    from plot_train.train.callbacks import KittiAPCallback, SetEpochCallback
    from plot_train.train.console import EpochLine

    ckpts = str(out_dir / "checkpoints")
    best = ModelCheckpoint(dirpath=ckpts, monitor=monitor_key(cfg), mode="max", save_top_k=1, filename="best-{epoch}")
    # Not ``save_last=True`` on ``best``: Lightning (2.6, model_checkpoint.py on_validation_end) writes
    # last.ckpt only when a top-k checkpoint was saved in the same step, so with a monitor it is the
    # best epoch, not the last one. This callback writes the latest weights at every epoch's end.
    latest = ModelCheckpoint(dirpath=ckpts, monitor=None, save_top_k=1, filename="last", every_n_epochs=1,
                             save_on_train_epoch_end=True, enable_version_counter=False)
    averaging = []
    if cfg.optim.ema_decay is not None:
        from lightning.pytorch.callbacks import EMAWeightAveraging

        # Lightning swaps the average in for validation, writes it as the checkpoints' state_dict
        # (the raw weights under current_model_state, for resuming) and copies it into the module
        # when training ends.
        averaging = [EMAWeightAveraging(decay=float(cfg.optim.ema_decay))]
    return [SetEpochCallback(), *averaging,
            KittiAPCallback(classes=cfg.data.classes, iou_thresholds=cfg.eval.iou_thresholds),
            best, latest, LearningRateMonitor(logging_interval="epoch"),
            EpochLine(monitor=monitor_key(cfg), every_epoch=not bar)]


def build_trainer(cfg: TrainConfig, out_dir: str | Path, *, progress: bool | None = None,
                  limit_train_batches: int | float | None = None):
    """The Trainer with checkpoints, CSV (+ TensorBoard when installed) logs and progress output.

    Checkpoints in ``out_dir/checkpoints``: ``last.ckpt`` (the weights at the end of the latest
    epoch; resume from it) and ``best-epoch=N.ckpt`` (the best :func:`monitor_key`).
    ``trainer.checkpoint_callback`` is the best one; :func:`latest_checkpoint` gives the last one.
    ``progress``: True = Lightning's bar, False = one log line per epoch, None = the bar on a
    terminal, lines otherwise (:func:`plot_train.train.console.show_bar`).
    ``limit_train_batches``: an int (batches) or a fraction of each epoch (debugging).
    """
    import lightning as L

    from plot_train.train.console import show_bar

    out_dir = Path(out_dir)
    bar = show_bar(progress)
    t = cfg.trainer
    # TrainerConfig's fields are named as the Trainer's arguments (its docstring)
    trainer_args = {**dataclasses.asdict(t), "devices": parse_devices(t.devices)}
    if limit_train_batches is not None:
        trainer_args["limit_train_batches"] = limit_train_batches
    return L.Trainer(**trainer_args, default_root_dir=str(out_dir), logger=_loggers(out_dir),
                     callbacks=_callbacks(cfg, out_dir, bar), gradient_clip_val=cfg.optim.grad_clip,
                     enable_progress_bar=bar)


def build_predict_trainer(*, accelerator: str = "auto", devices: int | str = 1):
    """A Trainer for ``trainer.predict`` alone: no logger, checkpoints or bar; one device by default,
    so that every prediction lands in this process."""
    import lightning as L

    return L.Trainer(accelerator=accelerator, devices=devices, logger=False, enable_progress_bar=False,
                     enable_checkpointing=False)
