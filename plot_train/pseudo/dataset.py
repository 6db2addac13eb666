"""PseudoLabelDataset: a detector data set whose labels PLOT makes on the fly (or loads cached).

It wraps the detector's data set (``plot_train.train`` builds one and hands it in, so this package
never imports the trainer) and swaps its label source for a :class:`PlotLabelSource`: each item
runs, or loads from the shared cache, the PLOT window of its keyframe and yields the detector's
sample for it. Safe in DataLoader workers and under DDP: the label source rebuilds its backends
per process and the cache locks per window.
"""

from __future__ import annotations

import torch

from plot_train.pseudo.source import PlotLabelSource


class PseudoLabelDataset(torch.utils.data.Dataset):
    """``base`` is a data set with ``ids`` (frame ids), a ``label_source`` attribute it reads labels
    through, and ``__getitem__``; e.g. :class:`plot_train.train.kitti_dataset.KittiDetectionDataset`."""

    def __init__(self, base, source: PlotLabelSource) -> None:
        missing = [i for i in base.ids if i not in source.specs]
        if missing:
            raise KeyError(f"{len(missing)} frames of the data set have no PLOT window, e.g. {missing[:3]}")
        self.base = base
        self.source = source
        base.label_source = source

    def __len__(self) -> int:
        return len(self.base)

    def __getitem__(self, index: int):
        return self.base[index]

    def set_epoch(self, epoch: int) -> None:
        if hasattr(self.base, "set_epoch"):
            self.base.set_epoch(epoch)
