"""Callbacks: fresh augmentation draws per epoch, and KITTI AP on the validation set every epoch."""

from __future__ import annotations

import logging

import lightning as L
import torch

from plot_train.data.kitti.objects import KittiObject
from plot_train.train.seeds import scored_as_written

log = logging.getLogger(__name__)


class SetEpochCallback(L.Callback):
    """Tell the training data set the epoch (its random draws are seeded by (seed, epoch, index))."""

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        dm = trainer.datamodule
        if dm is not None and getattr(dm, "train_dataset", None) is not None:
            dm.train_dataset.set_epoch(trainer.current_epoch)


def kitti_ap(gt: dict[str, list[KittiObject]], dt: dict[str, list[KittiObject]], classes: tuple[str, ...],
             iou_thresholds: tuple[float, ...]) -> dict[str, float]:
    """Moderate AP (R40, %) per class / metric / IoU through ``plot_train.eval.kitti_ap``.

    Keys like ``AP3d_R40/Car/0.5/moderate``; frames in ``gt`` without detections count as empty.
    """
    from plot_train.eval.kitti_ap import evaluate_frames

    res = evaluate_frames(gt, dt, classes, iou_thresholds).ap_result()
    out = {}
    for cls in res.classes:
        for metric, key in (("3d", "AP3d"), ("bev", "APbev"), ("2d", "AP2d")):
            for iou in res.iou_thresholds(cls):  # written as KittiEvalConfig's default label, str(iou)
                for diff, v in zip(("easy", "moderate", "hard"), res.ap(cls, metric, iou, "R40")):
                    out[f"{key}_R40/{cls}/{iou}/{diff}"] = float("nan") if v is None else float(v)
    return out


class KittiAPCallback(L.Callback):
    """After each validation epoch: gather the module's ``predictions`` (all DDP ranks), evaluate
    them as written to label files (:func:`plot_train.train.seeds.scored_as_written`, as the final
    comparison scores them) against the validation data set's labels, log
    ``val/AP3d_R40/<cls>/<iou>/moderate`` etc."""

    def __init__(self, *, classes: tuple[str, ...], iou_thresholds: tuple[float, ...]) -> None:
        self.classes = tuple(classes)
        self.iou_thresholds = tuple(iou_thresholds)
        self.last: dict[str, float] = {}

    def on_validation_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.sanity_checking:
            return
        preds = dict(pl_module.predictions)
        if torch.distributed.is_available() and torch.distributed.is_initialized():
            parts = [None] * torch.distributed.get_world_size()
            torch.distributed.all_gather_object(parts, preds)
            preds = {k: v for p in parts for k, v in p.items()}
        _, preds = scored_as_written(preds)
        ds = trainer.datamodule.val_dataset
        gt = {fid: ds.objects(fid) for fid in preds}
        if not gt:
            return
        self.last = kitti_ap(gt, preds, self.classes, self.iou_thresholds)
        for k, v in self.last.items():
            if k.endswith("/moderate") and "/easy" not in k:
                pl_module.log(f"val/{k}", v, rank_zero_only=True, sync_dist=False)
        main = f"AP3d_R40/{self.classes[0]}/{self.iou_thresholds[0]}/moderate"
        log.debug("epoch %d: %s = %.2f", trainer.current_epoch, main, self.last.get(main, float("nan")))
