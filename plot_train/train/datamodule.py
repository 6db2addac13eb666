"""The LightningDataModule: train (augmented, any label source), val (real labels) and predict
(any frames, no labels needed) KITTI data sets."""

from __future__ import annotations

from collections.abc import Sequence

import lightning as L
import torch

from plot_train.train.config import TrainConfig
from plot_train.train.kitti_dataset import KittiDetectionDataset, LabelSource, collate
from plot_train.train.pseudo_dataset import PseudoLabelDataset, WindowedLabelSource


class EpochPermutation(torch.utils.data.Sampler):
    """A fresh ``randperm(n, generator)`` per pass, drawn when the pass starts.

    ``RandomSampler(generator=g)`` draws a second, empty permutation from ``g`` when it is iterated
    past its end. Lightning stops a main-process loader at its known length, DataLoader workers
    prefetch to the end: so ``data.num_workers`` > 0 used to shift ``g`` by one draw per epoch and
    train on another order from the second epoch on. Here the draws are the same either way, and
    those of a main-process run with ``RandomSampler`` (every earlier single-process run's order is
    kept; tests/detector/test_speed_switches.py). Under DDP Lightning wraps this sampler
    (``DistributedSamplerWrapper``: each rank a share of the same permutation) where it replaced
    ``RandomSampler`` by a ``DistributedSampler``, so a DDP run's order differs from before."""

    def __init__(self, n: int, generator: torch.Generator) -> None:
        self.n, self.generator = int(n), generator

    def __len__(self) -> int:
        return self.n

    def __iter__(self):
        yield from torch.randperm(self.n, generator=self.generator).tolist()


class KittiDataModule(L.LightningDataModule):
    """cfg: the training config (data / augment / seed sections); train_label_source replaces
    ``label_2`` for training (pseudo-labels); validation always reads ``label_2`` unless
    ``val_label_source`` is given. ``root`` overrides ``cfg.data.root``. ``predict_frames``: what
    ``trainer.predict`` runs on, a split name or a list of frame ids (None = the validation split)."""

    def __init__(self, *, cfg: TrainConfig, root: str | None = None, train_label_source: LabelSource | None = None,
                 val_label_source: LabelSource | None = None, num_heading_bins: int = 12,
                 predict_frames: str | Sequence[str] | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        self.root = root or cfg.data.root
        self.train_label_source = train_label_source
        self.val_label_source = val_label_source
        self.num_heading_bins = num_heading_bins
        self.predict_frames = predict_frames if predict_frames is None or isinstance(predict_frames, str) \
            else list(predict_frames)
        self.train_dataset: KittiDetectionDataset | None = None
        self.val_dataset: KittiDetectionDataset | None = None
        self.predict_dataset: KittiDetectionDataset | None = None

    def _dataset(self, split: str | list[str], augment: bool, source: LabelSource | None) -> KittiDetectionDataset:
        """A PseudoLabelDataset where ``source`` labels by PLOT windows, else a KittiDetectionDataset."""
        d = self.cfg.data
        kw = dict(root=self.root, split=split, resolution=d.resolution, classes=d.classes, filters=d.filters,
                  augment=self.cfg.augment if augment else None, num_heading_bins=self.num_heading_bins,
                  seed=self.cfg.seed)
        if isinstance(source, WindowedLabelSource):
            return PseudoLabelDataset(source=source, **kw)
        return KittiDetectionDataset(label_source=source, **kw)

    def setup(self, stage: str | None = None) -> None:
        if stage in (None, "fit") and self.train_dataset is None:
            # any label source serves (pseudo.source.LabelSource: PLOT labels made per window or cached)
            self.train_dataset = self._dataset(self.cfg.data.train_split, True, self.train_label_source)
        if stage in (None, "fit", "validate") and self.val_dataset is None:
            self.val_dataset = self._dataset(self.cfg.data.val_split, False, self.val_label_source)
        if stage in (None, "predict") and self.predict_dataset is None:
            frames = self.cfg.data.val_split if self.predict_frames is None else self.predict_frames
            self.predict_dataset = self._dataset(frames, False, self.val_label_source)

    def _loader(self, ds, shuffle: bool) -> torch.utils.data.DataLoader:
        d = self.cfg.data
        g = torch.Generator()
        g.manual_seed(self.cfg.seed)
        # Not persistent: each epoch's workers are forked after SetEpochCallback set the epoch (a
        # persistent worker would keep the first epoch's augmentation draws).
        return torch.utils.data.DataLoader(ds, batch_size=d.batch_size, sampler=EpochPermutation(len(ds), g)
                                           if shuffle else None, num_workers=d.num_workers, collate_fn=collate,
                                           generator=g, drop_last=False, persistent_workers=False)

    def train_dataloader(self):
        return self._loader(self.train_dataset, True)

    def val_dataloader(self):
        return self._loader(self.val_dataset, False)

    def predict_dataloader(self):
        return self._loader(self.predict_dataset, False)
