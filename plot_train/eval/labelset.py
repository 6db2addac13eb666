"""Columnar KITTI labels of many frames, and loading them from ``label_2``-style folders.

The evaluators work on whole data sets at once (vectorised over every object of every frame),
so labels are held as one array per field rather than as lists of objects.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class LabelSet:
    """KITTI objects of many frames, one array entry per object (all arrays share length N).

    Fields (KITTI ``label_2`` columns, rectified camera 0 frame, metres, radians):
        frame: (N,) int, index into ``frame_names``.
        type: (N,) str, class name as written in the file (compared case-insensitively, as the
            devkit's ``strcasecmp`` does).
        truncated: (N,) float in [0, 1]. occluded: (N,) int {0, 1, 2, 3}.
        alpha: (N,) observation angle. bbox: (N, 4) (left, top, right, bottom) pixels.
        box7: (N, 7) [x, y, z, h, w, l, ry], location = bottom centre.
        score: (N,) float; NaN for ground truth.
        frame_names: names (file stems) of the frames, F entries; frames may hold no objects.
    """

    frame: np.ndarray
    type: np.ndarray
    truncated: np.ndarray
    occluded: np.ndarray
    alpha: np.ndarray
    bbox: np.ndarray
    box7: np.ndarray
    score: np.ndarray
    frame_names: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        n = len(self.frame)
        for name in ("type", "truncated", "occluded", "alpha", "bbox", "box7", "score"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"LabelSet.{name} has {len(getattr(self, name))} rows, frame has {n}")

    def __len__(self) -> int:
        return len(self.frame)

    @property
    def num_frames(self) -> int:
        return len(self.frame_names)

    @property
    def type_lower(self) -> np.ndarray:
        return np.char.lower(self.type.astype(str)) if len(self) else self.type.astype(str)

    @staticmethod
    def empty(frame_names: list[str] | None = None) -> LabelSet:
        return LabelSet(
            frame=np.zeros(0, dtype=np.int64), type=np.zeros(0, dtype="<U16"),
            truncated=np.zeros(0), occluded=np.zeros(0, dtype=np.int64), alpha=np.zeros(0),
            bbox=np.zeros((0, 4)), box7=np.zeros((0, 7)), score=np.zeros(0),
            frame_names=list(frame_names or []),
        )

    @staticmethod
    def from_objects(frames: list[list], frame_names: list[str] | None = None) -> LabelSet:
        """Build from per-frame lists of :class:`~plot_train.data.kitti.objects.KittiObject`."""
        names = list(frame_names) if frame_names is not None else [f"{i:06d}" for i in range(len(frames))]
        if len(names) != len(frames):
            raise ValueError(f"{len(frames)} frames but {len(names)} frame names")
        rows = [(fi, o) for fi, objs in enumerate(frames) for o in objs]
        if not rows:
            return LabelSet.empty(names)
        return LabelSet(
            frame=np.array([fi for fi, _ in rows], dtype=np.int64),
            type=np.array([o.type for _, o in rows]),
            truncated=np.array([o.truncated for _, o in rows], dtype=np.float64),
            occluded=np.array([o.occluded for _, o in rows], dtype=np.int64),
            alpha=np.array([o.alpha for _, o in rows], dtype=np.float64),
            bbox=np.array([o.bbox for _, o in rows], dtype=np.float64).reshape(-1, 4),
            box7=np.array([[*o.location, *o.dims, o.ry] for _, o in rows], dtype=np.float64).reshape(-1, 7),
            score=np.array([np.nan if o.score is None else o.score for _, o in rows], dtype=np.float64),
            frame_names=names,
        )

    def subset(self, mask: np.ndarray) -> LabelSet:
        """The objects where ``mask`` is true (frames are kept)."""
        return LabelSet(self.frame[mask], self.type[mask], self.truncated[mask], self.occluded[mask],
                        self.alpha[mask], self.bbox[mask], self.box7[mask], self.score[mask],
                        list(self.frame_names))


def read_label_folder_file(path: str | os.PathLike) -> list:
    """Objects of one label file (:func:`plot_train.data.kitti.labels.read_label_file`)."""
    from plot_train.data.kitti.labels import read_label_file

    return read_label_file(path)


def list_frames(gt_dir: str | os.PathLike, split: str | os.PathLike | None = None) -> list[str]:
    """Frame names to evaluate: the split file's lines (e.g. ``000001``) or every numbered ``*.txt`` of gt_dir."""
    gt_dir = Path(gt_dir)
    if not gt_dir.is_dir():
        raise FileNotFoundError(f"ground-truth folder not found: {gt_dir}")
    if split is not None:
        names = [ln.strip() for ln in Path(split).read_text().splitlines() if ln.strip()]
        missing = [n for n in names if not (gt_dir / f"{n}.txt").is_file()]
        if missing:
            raise FileNotFoundError(f"{len(missing)} frames of split {split} have no ground truth in "
                                    f"{gt_dir}, e.g. {missing[0]}.txt")
        return names
    # KITTI label files are named by frame number; calib.txt, poses.txt and the like are not labels
    return sorted(p.stem for p in gt_dir.glob("*.txt") if p.stem.isdigit())


def load_label_folder(folder: str | os.PathLike, frame_names: list[str], *, detections: bool,
                      default_score: float | None = None) -> LabelSet:
    """Read ``folder/<name>.txt`` for every frame name into one LabelSet (:func:`read_label_folder`)."""
    frames = read_label_folder(folder, frame_names, detections=detections, default_score=default_score)
    return LabelSet.from_objects(frames, frame_names)


def read_label_folder(folder: str | os.PathLike, frame_names: list[str], *, detections: bool,
                      default_score: float | None = None) -> list[list]:
    """The KittiObjects of ``folder/<name>.txt`` for every frame name, in ``frame_names`` order.

    For detections a missing file means no detections in that frame (as the issue asks; the
    devkit would refuse). Detection lines need the 16th (score) column; without it a line takes
    ``default_score`` if given, else the file is rejected with an error naming it (the devkit
    silently drops such lines, which turns any score-less file into AP 0).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"label folder not found: {folder}")
    frames = []
    for name in frame_names:
        path = folder / f"{name}.txt"
        if not path.is_file():
            if detections:
                frames.append([])
                continue
            raise FileNotFoundError(f"ground-truth file missing: {path}")
        objs = read_label_folder_file(path)
        if detections:
            for o in objs:
                if o.score is None:
                    if default_score is None:
                        raise ValueError(f"{path}: detection of type {o.type} has no score (16th column); "
                                         "pass a default score to evaluate score-less labels")
                    o.score = float(default_score)
        frames.append(objs)
    return frames
