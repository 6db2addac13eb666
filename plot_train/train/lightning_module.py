"""The LightningModule: MonoDETR + its set criterion, AdamW with step decay, predictions for eval."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import lightning as L
import torch
from monodetr import (
    build_criterion,
    build_model,
    config_from_dict,
    decode_detections,
    matched_depth_errors,
    summarise_depth_errors,
)
from torch import nn

from plot_train.data.kitti.objects import KittiObject
from plot_train.train.kitti_dataset import Batch
from plot_train.train.targets import detections_to_objects


class MonoDETRModule(L.LightningModule):
    """Training / validation / prediction of the detector.

    model_config: the ``model`` section (dict, validated by :func:`monodetr.config_from_dict`);
    classes: class names in label order; optim: lr, weight_decay, decay_rate, decay_epochs,
    decay_norms (see :func:`parameter_groups`), warmup_epochs, warmup_init_lr (see
    :class:`EpochLearningRate`); ``channels_last`` / ``fused_optimizer``: the speed
    switches of :class:`plot_train.train.config.SpeedConfig` (results equal up to float rounding).
    Validation and prediction steps store KITTI objects per frame in ``self.predictions``
    (frame id -> objects of the original image), read by the AP callback and the predict command.
    Validation also logs each depth estimate's bias and MAE on the matched queries
    (``val/depth_bias/<mean|direct|geo|map>``, ``val/depth_mae/...``, metres) and keeps the last
    epoch's in ``self.val_depth`` (under DDP: rank 0's share of the validation frames).
    """

    def __init__(self, *, model_config: dict[str, Any], classes: tuple[str, ...], lr: float = 2e-4,
                 weight_decay: float = 1e-4, decay_rate: float = 0.1,
                 decay_epochs: tuple[int, ...] = (125, 165), decay_norms: bool = True,
                 warmup_epochs: int = 0, warmup_init_lr: float = 1e-5,
                 channels_last: bool = False, fused_optimizer: bool = False) -> None:
        super().__init__()
        self.save_hyperparameters()
        self.model_cfg = config_from_dict(model_config)
        if self.model_cfg.num_classes != len(classes):
            raise ValueError(f"model.num_classes is {self.model_cfg.num_classes} but data.classes has "
                             f"{len(classes)} names {tuple(classes)}")
        self.classes = tuple(classes)
        self.model = build_model(self.model_cfg)
        if channels_last:  # the backbone follows its weights' memory format (monodetr.backbone)
            self.model.backbone.to(memory_format=torch.channels_last)
        self.criterion = build_criterion(self.model_cfg)
        self.predictions: dict[str, list[KittiObject]] = {}
        self.val_depth: dict[str, float] = {}
        self._depth_errors: dict[str, list[torch.Tensor]] = {}

    def forward(self, images: torch.Tensor, P2: torch.Tensor):
        return self.model(images, P2)

    def _losses(self, batch: Batch):
        out = self.model(batch.images, batch.P2)
        return out, self.criterion(out, batch.targets, batch.images.shape[-2])

    def training_step(self, batch: Batch, batch_idx: int) -> torch.Tensor:
        _, losses = self._losses(batch)
        bs = len(batch)
        for name, value in losses.terms.items():
            self.log(f"train/{name}", value.detach(), batch_size=bs)
        self.log("train/loss", losses.total.detach(), prog_bar=True, batch_size=bs)
        return losses.total

    def _decode(self, out, batch: Batch) -> None:
        d = self.model_cfg.decode
        H, W = batch.images.shape[-2:]
        dets = decode_detections(out, batch.P2, (H, W), num_queries=self.model_cfg.num_queries,
                                 heading=self.model.heading_coder, topk=d.topk, threshold=d.threshold)
        for fid, det, n2i, size in zip(batch.frame_ids, dets, batch.net_to_image, batch.image_sizes):
            self.predictions[fid] = detections_to_objects(det, classes=self.classes, net_to_image=n2i, image_wh=size)

    def on_validation_epoch_start(self) -> None:
        self.predictions = {}
        self._depth_errors = {}

    def validation_step(self, batch: Batch, batch_idx: int) -> None:
        out, losses = self._losses(batch)
        self.log("val/loss", losses.total, batch_size=len(batch), sync_dist=True)
        self._decode(out, batch)
        final = out.final.select_queries(self.model_cfg.num_queries)
        targets = [t.to(final.depth.device) for t in batch.targets]
        errors = matched_depth_errors(final, targets, self.criterion.match(final, targets, 1))
        for k, v in errors.items():
            self._depth_errors.setdefault(k, []).append(v)

    def on_validation_epoch_end(self) -> None:
        if self.trainer.sanity_checking:
            return
        self.val_depth = summarise_depth_errors(self._depth_errors)
        for k, v in self.val_depth.items():
            self.log(f"val/{k}", v, rank_zero_only=True, sync_dist=False)

    def on_predict_epoch_start(self) -> None:
        self.predictions = {}

    def predict_step(self, batch: Batch, batch_idx: int) -> list[str]:
        """Decodes into ``self.predictions``; returns the batch's frame ids (Lightning warns on None)."""
        out = self.model(batch.images, batch.P2)
        self._decode(out, batch)
        return list(batch.frame_ids)

    def configure_optimizers(self):
        hp = self.hparams
        groups = parameter_groups(self.model, weight_decay=hp.weight_decay, decay_norms=hp.get("decay_norms", True))
        # fused: one kernel over all tensors; None keeps PyTorch's default (a per-tensor loop on CPU)
        opt = torch.optim.AdamW(groups, lr=hp.lr, fused=True if hp.get("fused_optimizer") else None)
        warmup = int(hp.get("warmup_epochs", 0))
        if warmup:
            factor = EpochLearningRate(base_lr=hp.lr, decay_rate=hp.decay_rate, decay_epochs=tuple(hp.decay_epochs),
                                       warmup_epochs=warmup, warmup_init_lr=hp.warmup_init_lr)
            sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
        else:  # the official schedule, as every run before the warmup switch
            sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=list(hp.decay_epochs), gamma=hp.decay_rate)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "epoch"}}


@dataclass(frozen=True)
class EpochLearningRate:
    """The learning rate of epoch ``e`` (0-based) over ``base_lr``, a :class:`LambdaLR` factor: a
    half-cosine warmup ``init + (base - init) (1 - cos(pi e / W)) / 2`` for e < W (MonoDETR's
    ``CosineWarmupLR``: epoch 0 trains at ``warmup_init_lr``, epoch W at ``base_lr``), then
    ``decay_rate`` once per milestone of ``decay_epochs`` reached (counted from the start of training).
    A dataclass rather than a closure so that the scheduler's state pickles into the checkpoint."""

    base_lr: float
    decay_rate: float
    decay_epochs: tuple[int, ...]
    warmup_epochs: int
    warmup_init_lr: float

    def __call__(self, epoch: int) -> float:
        if epoch < self.warmup_epochs:
            init = self.warmup_init_lr
            lr = init + (self.base_lr - init) * (1.0 - math.cos(math.pi * epoch / self.warmup_epochs)) / 2.0
            return lr / self.base_lr
        return self.decay_rate ** sum(epoch >= m for m in self.decay_epochs)


_NORMS = (nn.GroupNorm, nn.LayerNorm, nn.modules.batchnorm._NormBase)


def parameter_groups(model: nn.Module, *, weight_decay: float, decay_norms: bool = True) -> list[dict[str, Any]]:
    """AdamW parameter groups: no weight decay on biases, as the official optimiser
    (MonoDETR ``optimizer_helper.py``: every parameter with ``bias`` in its name goes to a group with
    weight_decay 0); with ``decay_norms`` False none on the scales of GroupNorm / LayerNorm /
    BatchNorm either (the official run decays them: they are named ``weight``). Decaying a norm's
    scale pulls it to 0 and so shrinks the whole normalised feature, which a from-scratch model
    with few iterations cannot afford. Frozen parameters are left out."""
    norm_params = {id(p) for m in model.modules() if isinstance(m, _NORMS) for p in m.parameters(recurse=False)}
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        if not p.requires_grad:
            continue
        exempt = "bias" in name or (not decay_norms and id(p) in norm_params)
        (no_decay if exempt else decay).append(p)
    return [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]
