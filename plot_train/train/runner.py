"""Train and predict as functions (the commands, self-training rounds and the demo call these)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from plot_train.data.kitti.objects import KittiObject
from plot_train.train.config import TrainConfig, replace


def fit(cfg: TrainConfig, out_dir: str | Path, *, train_label_source=None, init_from: str | Path | None = None,
        resume: str | Path | None = None, progress: bool = True):
    """Train the detector; returns ``(module, last_checkpoint_path)``.

    ``train_label_source``: frame id -> objects for training (None = the data set's label_2);
    validation always uses the real label_2. ``init_from``: a checkpoint whose weights start this
    run (self-training rounds) with a fresh optimizer; ``resume``: continue that run exactly.
    """
    import lightning as L
    import torch

    from plot_train.train.command_train import build_module, build_trainer, latest_checkpoint
    from plot_train.train.datamodule import KittiDataModule

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    dm = KittiDataModule(cfg=cfg, train_label_source=train_label_source)
    module = build_module(cfg)
    if init_from is not None:
        state = torch.load(str(init_from), map_location="cpu", weights_only=False)["state_dict"]
        module.load_state_dict(state)
    trainer = build_trainer(cfg, out, progress=progress)
    trainer.fit(module, datamodule=dm, ckpt_path=None if resume is None else str(resume))
    # The last checkpoint, not the best one: "best" is picked by validation AP, and the comparisons
    # that call this (standalone, self-training) score on those same validation frames. The module
    # returned holds the last epoch's weights too.
    last = latest_checkpoint(trainer)
    return module, Path(last) if last else None


def predict(module, cfg: TrainConfig, split: str | list[str], root: str | Path | None = None,
            batch_size: int | None = None, accelerator: str = "auto",
            devices: int | str = 1) -> dict[str, list[KittiObject]]:
    """KITTI objects per frame id of ``split`` (a split name or a list of ids) from ``module``."""
    import lightning as L

    from plot_train.train.datamodule import KittiDataModule

    cfg = replace(cfg, "data", root=str(root) if root is not None else None, batch_size=batch_size, num_workers=0)
    if isinstance(split, list):
        cfg = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, val_split="all"))
    else:
        cfg = replace(cfg, "data", val_split=split)
    dm = KittiDataModule(cfg=cfg)
    dm.setup("predict")
    if isinstance(split, list):
        dm.val_dataset.ids = list(split)
    trainer = L.Trainer(accelerator=accelerator, devices=devices, logger=False,
                        enable_progress_bar=False, enable_checkpointing=False)
    module.predictions = {}
    trainer.predict(module, datamodule=dm, return_predictions=False)
    return {fid: module.predictions.get(fid, []) for fid in dm.val_dataset.ids}


def load_module(ckpt: str | Path):
    from plot_train.train.lightning_module import MonoDETRModule

    return MonoDETRModule.load_from_checkpoint(str(ckpt), map_location="cpu")
