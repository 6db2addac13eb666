"""The KITTI object record: one line of a ``label_2`` file.

Convention (KITTI object devkit, ``readme.txt``):
    x right, y down, z forward, metres, in KITTI's rectified camera 0 frame, the one the full
    projection ``P2`` maps into image 2 (label files; PLOT's in-memory labels are in camera 2's own
    frame, ``plot_train.data.kitti.labels.to_label_frame`` moves them).
    ``location`` is the centre of the box's *bottom* face (y is the largest of the box).
    ``dims`` are (h, w, l) in metres; l lies along the object's own x axis, h along -y.
    ``ry`` is the yaw about +y in [-pi, pi); ry = 0 points the object's l axis along +x.
    ``alpha`` is the observation angle: alpha = ry - atan2(x, z), wrapped to [-pi, pi).
    ``bbox`` is (left, top, right, bottom) in pixels of the left colour image.
    ``truncated`` is a float in [0, 1]; ``occluded`` an int in {0, 1, 2, 3}.
    ``score`` is only written (as a 16th column) for detections; ground truth has None.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

KITTI_CLASSES = (
    "Car", "Van", "Truck", "Pedestrian", "Person_sitting", "Cyclist", "Tram", "Misc", "DontCare",
)


@dataclass
class KittiObject:
    """One object of a KITTI ``label_2`` file (see the module docstring for frames and units)."""

    type: str
    truncated: float = 0.0
    occluded: int = 0
    alpha: float = -10.0
    bbox: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=np.float64))
    dims: np.ndarray = field(default_factory=lambda: np.full(3, -1.0))  # (h, w, l) metres
    location: np.ndarray = field(default_factory=lambda: np.full(3, -1000.0))  # bottom centre, metres
    ry: float = -10.0
    score: float | None = None

    def __post_init__(self) -> None:
        self.bbox = np.asarray(self.bbox, dtype=np.float64).reshape(4)
        self.dims = np.asarray(self.dims, dtype=np.float64).reshape(3)
        self.location = np.asarray(self.location, dtype=np.float64).reshape(3)
        self.truncated = float(self.truncated)
        self.occluded = int(self.occluded)
        self.alpha = float(self.alpha)
        self.ry = float(self.ry)
        if self.score is not None:
            self.score = float(self.score)
