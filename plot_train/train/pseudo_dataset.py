"""PseudoLabelDataset: the data set ``plot-train train --pseudo plot`` trains on.

KITTI-layout frames (images, calibration) whose labels PLOT makes on the fly, one video window per
keyframe, or reads from the shared label cache: a :class:`KittiDetectionDataset` whose label
source is a windowed PLOT source (:class:`plot_train.pseudo.source.PlotLabelSource`: ``specs`` maps
each frame id to the window task that labels it). It lives in ``train/`` because it yields the
detector's samples, and ``pseudo/`` may not import the trainer. Safe in DataLoader workers and
under DDP: the label source builds its backends once per process and the cache locks per window.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from plot_train.train.kitti_dataset import KittiDetectionDataset


@runtime_checkable
class WindowedLabelSource(Protocol):
    """A label source that labels frames by their video window (``specs``: frame id -> window task)."""

    specs: dict

    def __call__(self, frame_id: str) -> list: ...

    def prefetch(self, progress: bool = True) -> dict[str, Any]: ...


class PseudoLabelDataset(KittiDetectionDataset):
    """Frames of ``split`` with PLOT labels from ``source`` (a :class:`WindowedLabelSource`).

    Every frame must have a window: a frame the source cannot label raises KeyError naming it up
    front, not in a DataLoader worker mid-epoch. The other keywords are KittiDetectionDataset's.
    """

    def __init__(self, *, source: WindowedLabelSource, **kwargs: Any) -> None:
        super().__init__(label_source=source, **kwargs)
        missing = [i for i in self.ids if i not in source.specs]
        if missing:
            raise KeyError(f"{self.root}: {len(missing)} frames of the split have no PLOT window, "
                           f"e.g. {missing[:3]}")
        self.source = source

    def prefetch(self, progress: bool = True) -> dict[str, Any]:
        """Label (or load from the cache) every window of the split now; counts for a summary table."""
        return self.source.prefetch(progress=progress)
