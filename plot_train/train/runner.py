"""Train and predict as functions: the one ``fit`` that every command, the self-training rounds, the
standalone comparison, the demo and the ablation bench go through, and ``predict``."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from plot_train.data.kitti.objects import KittiObject
from plot_train.train.config import TrainConfig, replace


@dataclass(frozen=True)
class FitResult:
    """What a training run leaves: ``module`` with the last epoch's weights; ``last_checkpoint``
    (those weights on disk, None when no epoch finished) and ``best_checkpoint`` (the best
    validated epoch, None when no validation ran); ``val_ap``: the last validation's AP (R40, %)
    keyed like ``AP3d_R40/Car/0.5/moderate`` (empty when none ran); ``val_depth``: the last
    validation's depth bias / MAE per estimate (metres, ``depth_mae/direct`` ...; see
    :class:`~plot_train.train.lightning_module.MonoDETRModule`); ``seconds`` of ``trainer.fit``
    (wall); ``is_global_zero``: this process is the one that writes reports (DDP rank 0)."""

    module: Any
    last_checkpoint: Path | None
    best_checkpoint: Path | None
    seconds: float
    val_ap: dict[str, float] = field(default_factory=dict)
    is_global_zero: bool = True
    val_depth: dict[str, float] = field(default_factory=dict)


def fit(cfg: TrainConfig, out_dir: str | Path, *, train_label_source=None, init_from: str | Path | None = None,
        resume: str | Path | None = None, progress: bool | None = None,
        limit_train_batches: int | float | None = None) -> FitResult:
    """Train the detector of ``cfg``, writing checkpoints and logs under ``out_dir``.

    ``train_label_source``: frame id -> objects for training (None = the data set's label_2);
    validation always uses the real label_2. ``init_from``: a checkpoint whose weights start this
    run (self-training rounds) with a fresh optimizer; ``resume``: continue that run exactly.
    ``progress`` and ``limit_train_batches``: see :func:`plot_train.train.build.build_trainer`.
    """
    import lightning as L
    import torch

    from plot_train.train.build import build_datamodule, build_module, build_trainer, latest_checkpoint
    from plot_train.train.callbacks import KittiAPCallback

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    dm = build_datamodule(cfg, train_label_source=train_label_source)
    module = build_module(cfg)
    if init_from is not None:
        state = torch.load(str(init_from), map_location="cpu", weights_only=False)["state_dict"]
        module.load_state_dict(state)
    trainer = build_trainer(cfg, out, progress=progress, limit_train_batches=limit_train_batches)
    t0 = time.perf_counter()
    trainer.fit(module, datamodule=dm, ckpt_path=None if resume is None else str(resume))
    seconds = time.perf_counter() - t0
    # The last checkpoint is what the comparisons (standalone, self-training) go on with, not the
    # best one: "best" is picked by validation AP, and they score on those same validation frames.
    last = latest_checkpoint(trainer)
    best = trainer.checkpoint_callback.best_model_path if trainer.checkpoint_callback else ""
    ap_cb = next((c for c in trainer.callbacks if isinstance(c, KittiAPCallback)), None)
    return FitResult(module=module, last_checkpoint=Path(last) if last else None,
                     best_checkpoint=Path(best) if best else None, seconds=seconds,
                     val_ap=dict(ap_cb.last) if ap_cb else {}, is_global_zero=trainer.is_global_zero,
                     val_depth=dict(module.val_depth))


def predict(module, cfg: TrainConfig, frames: str | Sequence[str], *, accelerator: str = "auto",
            devices: int | str = 1) -> dict[str, list[KittiObject]]:
    """KITTI objects (original-image frame, rectified camera 0) per frame id of ``frames`` (a split
    name of ``cfg.data.root`` or a list of frame ids) from ``module``, at ``cfg.data``'s resolution
    and batch size, in this process (data loading too: workers 0)."""
    from plot_train.train.build import build_datamodule, build_predict_trainer

    cfg = replace(cfg, "data", num_workers=0)
    dm = build_datamodule(cfg, predict_frames=frames if isinstance(frames, str) else list(frames))
    dm.setup("predict")
    trainer = build_predict_trainer(accelerator=accelerator, devices=devices)
    module.predictions = {}
    trainer.predict(module, datamodule=dm, return_predictions=False)
    return {fid: module.predictions.get(fid, []) for fid in dm.predict_dataset.ids}


def load_module(ckpt: str | Path):
    """The :class:`~plot_train.train.lightning_module.MonoDETRModule` of a Lightning checkpoint, on CPU."""
    from plot_train.train.lightning_module import MonoDETRModule

    return MonoDETRModule.load_from_checkpoint(str(ckpt), map_location="cpu")


def with_model_of(cfg: TrainConfig, module) -> TrainConfig:
    """``cfg`` with the model section and class names of a trained ``module`` (its checkpoint's)."""
    from plot_train.train.config import model_from_dict

    model = model_from_dict(module.hparams.model_config, "checkpoint hyper-parameters")
    return dataclasses.replace(cfg, model=model, data=dataclasses.replace(cfg.data, classes=tuple(module.classes)))
