"""Read labels that ``plot-train label`` wrote, for the PLOT label source's ``labels_dir`` mode.

``plot-train label --layout synthetic`` writes ``OUT/sequences/SSSS/label_2/FFFFFF.txt`` per frame
(sequence windows); ``--layout kitti-object`` writes ``OUT/training/label_2/NNNNNN.txt`` per
keyframe (keyframe windows). A frame with no file has no labels only if its window finished:
otherwise the pre-labeling is incomplete, which is an error, not an empty frame.
"""

from __future__ import annotations

from pathlib import Path

from plot_train.data.kitti.labels import read_label_file
from plot_train.data.kitti.objects import KittiObject
from plot_train.pseudo.windows import WindowSpec


def read_prelabeled(labels_dir: str | Path, frame_id: str, spec: WindowSpec) -> list[KittiObject]:
    """The labels of object frame ``frame_id`` (window ``spec``) from a ``plot-train label`` folder."""
    root = Path(labels_dir)
    candidates = [root / "training" / "label_2" / f"{frame_id}.txt"]
    if spec.keyframe is not None:
        candidates.insert(0, root / "sequences" / spec.sequence / "label_2" / f"{spec.keyframe:06d}.txt")
    for path in candidates:
        if path.is_file():
            return read_label_file(path)
    if not (root / "windows").is_dir():
        raise FileNotFoundError(f"{root}: not a `plot-train label` output folder (no windows/ markers)")
    raise FileNotFoundError(
        f"{root}: no labels for frame {frame_id} (sequence {spec.sequence}, frame {spec.keyframe}); "
        f"looked for {', '.join(str(c) for c in candidates)} - is the labeling finished?")
