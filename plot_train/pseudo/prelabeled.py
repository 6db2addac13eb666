"""Read labels that ``plot-train label`` wrote, for the PLOT label source's ``labels_dir`` mode.

A training keyframe of a synthetic world can have been labeled in either of its layouts:
``plot-train label --layout synthetic`` writes ``OUT/sequences/SSSS/label_2/FFFFFF.txt`` per frame
(sequence windows), ``--layout kitti-object`` writes ``OUT/training/label_2/NNNNNN.txt`` per keyframe
(keyframe windows). The sequence layout's file is read when both exist. A frame with no file is an
error (the pre-labeling is incomplete), not an empty frame; the KITTI-folder store says which.
Objects come back as written, in label_2's frame (rectified camera 0), which is what the trainer
wants: it projects them with the full P2, so nothing here moves them into PLOT's camera-2 frame.
"""

from __future__ import annotations

from pathlib import Path

from plot_train.data.kitti.objects import KittiObject
from plot_train.plot.label_store import KittiFolderStore
from plot_train.plot.windows import WindowTask


def read_prelabeled(labels_dir: str | Path, frame_id: str, task: WindowTask) -> list[KittiObject]:
    """The labels of object frame ``frame_id`` (labeled by ``task``) from a ``plot-train label`` folder."""
    views = [("training/label_2", frame_id)]
    if task.keyframe is not None:
        views.insert(0, (f"sequences/{task.sequence}/label_2", f"{task.keyframe:06d}"))
    return KittiFolderStore(labels_dir).read_first(
        views, f"frame {frame_id} (sequence {task.sequence}, frame {task.keyframe})")
