"""Loaders: KITTI raw, KITTI object (+ adjacent raw frames), KITTI tracking, KITTI-360, generic video.

Each loader indexes files and calibration into a :class:`FrameSequence` (no pixels decoded);
``FrameSequence.window`` and the builders in :mod:`.windows` give the Frame / Window types of
:mod:`plot_train.data.frames`. ``open_sequences(layout, path, ...)`` picks the loader by name,
with the layout names of ``plot-train label --layout``.
"""

from __future__ import annotations

import os

from plot_train.data.loaders._io import FileFormatError
from plot_train.data.loaders.source import FrameRecord, FrameSequence
from plot_train.data.loaders.windows import keyframe_span, keyframe_window, sequence_windows, window_spans

LAYOUTS = ("kitti-raw", "kitti-tracking", "kitti360", "video", "kitti-object")

__all__ = [
    "FileFormatError", "FrameRecord", "FrameSequence", "LAYOUTS", "keyframe_span", "keyframe_window",
    "open_sequences", "sequence_windows", "window_spans",
]


def open_sequences(layout: str, path: str | os.PathLike, *, sequences: list[str] | None = None,
                   split: str = "training", **kwargs) -> list[FrameSequence]:
    """FrameSequences of a dataset on disk, by layout name.

    kitti-raw: ``path`` is a DATE folder, a tree of them or one drive folder (``sequences``
    filters drive names). kitti-tracking: ``path`` holds ``training/`` (or is the split folder);
    ``sequences`` like ['0000', '0003'], default all. kitti360: ``path`` is the KITTI-360 root;
    ``sequences`` default the VSRD / MonoSOWA train split (``split='test'`` for 0010).
    video: ``path`` is a frame folder or a video file; ``kwargs`` go to ``load_video`` (K,
    intrinsics, k_file, fps). kitti-object has keyframe windows instead of sequences: use
    :class:`plot_train.data.loaders.kitti_object.KittiObjectAdjacent` / ``KittiObjectSet``.
    """
    if layout == "kitti-raw":
        from plot_train.data.loaders.kitti_raw import find_raw_drives, load_kitti_raw_drive

        drives = find_raw_drives(path, kwargs.get("camera", 2))
        if sequences:
            drives = [d for d in drives if d.name in set(sequences)]
        return [load_kitti_raw_drive(d, **kwargs) for d in drives]
    if layout == "kitti-tracking":
        from plot_train.data.loaders.kitti_tracking import (
            list_tracking_sequences,
            load_kitti_tracking_sequence,
        )

        names = sequences or list_tracking_sequences(path, split)
        return [load_kitti_tracking_sequence(path, s, split=split, **kwargs) for s in names]
    if layout == "kitti360":
        from plot_train.data.loaders.kitti360 import kitti360_split, load_kitti360_sequence

        names = sequences or list(kitti360_split("test" if split == "test" else "train"))
        return [load_kitti360_sequence(path, s, **kwargs) for s in names]
    if layout == "video":
        from plot_train.data.loaders.video import load_video

        return [load_video(path, **kwargs)]
    if layout == "kitti-object":
        raise ValueError("kitti-object yields keyframe windows, not sequences: use "
                         "plot_train.data.loaders.kitti_object.KittiObjectAdjacent or KittiObjectSet")
    raise ValueError(f"unknown layout {layout!r}; expected one of {LAYOUTS}")
