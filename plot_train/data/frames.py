"""Frames and windows: what every loader yields and every perception backend reads.

Convention:
    ``image`` is (H, W, 3) uint8 RGB.
    ``K`` is the (3, 3) intrinsic matrix of the rectified camera (pixels); the KITTI P2 offset
    (P2[:, 3], pixels * metres: the baseline to camera 0) is kept apart in ``p2_offset`` because PLOT
    reasons in camera 2's own frame (it back-projects with K alone). ``Frame.rect_to_cam_offset`` is
    that offset in metres, t = K^-1 P2[:, 3]: a point of KITTI's rectified camera 0 frame (the frame
    of ``label_2``) is at x + t in the frame's own camera. It is the one place the metric offset of a
    frame is computed; zero on synthetic worlds and plain video.
    ``key`` names the frame uniquely inside a dataset: (sequence, frame index). Simulated
    perception uses it to look the frame up in the synthetic world; real backends ignore it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Frame:
    """One video frame with its intrinsics. ``timestamp`` in seconds, ``key`` = (sequence, index)."""

    image: np.ndarray
    K: np.ndarray
    key: tuple[str, int]
    timestamp: float = 0.0
    p2_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def rect_to_cam_offset(self) -> np.ndarray:
        """(3,) metres, t = K^-1 p2_offset: rectified camera 0 -> this frame's camera is x + t
        (KITTI camera 2: ~ (0.06, 0, 0)); label_2 locations are PLOT's minus t (module docstring)."""
        return np.linalg.solve(np.asarray(self.K, np.float64), np.asarray(self.p2_offset, np.float64))

    @property
    def height(self) -> int:
        return int(self.image.shape[0])

    @property
    def width(self) -> int:
        return int(self.image.shape[1])


@dataclass
class Window:
    """Consecutive frames of one sequence that PLOT labels together.

    ``frames[i].key[1]`` increases with i. ``keyframe`` is the index into ``frames`` of the frame
    whose labels the KITTI object layout evaluates (the centre of a keyframe window), or None for
    sequence windows where every frame is labeled.
    """

    sequence: str
    frames: list[Frame]
    keyframe: int | None = None

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def frame_ids(self) -> list[int]:
        return [f.key[1] for f in self.frames]
