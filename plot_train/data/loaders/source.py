"""A loaded sequence: cheap per-frame records that become Frames and Windows only when asked.

A KITTI drive holds thousands of 1242 x 375 images (1.4 MB each decoded), so loaders index the
files and calibration up front and decode images per window. ``FrameSequence.window`` and the
builders in :mod:`plot_train.data.loaders.windows` return the Frame / Window types of
:mod:`plot_train.data.frames` that every perception backend reads.

Convention:
    ``K`` is the (3, 3) intrinsic matrix of the camera whose images the sequence holds (pixels).
    ``p2_offset`` is the KITTI ``P2[:, 3]`` column (pixels * metres), as Frame documents it.
    ``poses`` (T, 4, 4), where known, map this camera's frame at frame i into the camera frame
    of the sequence's first frame (cam_i -> cam_0; x right, y down, z forward, metres).
    ``velo_to_cam`` (4, 4), where known, maps Velodyne coordinates into this camera's frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from plot_train.data.frames import Frame, Window
from plot_train.data.loaders._io import read_image_rgb


@dataclass
class FrameRecord:
    """Where one frame's image (and LiDAR scan) lies, and its calibration. No pixels."""

    key: tuple[str, int]
    image_path: Path | None
    K: np.ndarray
    timestamp: float = 0.0
    p2_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    lidar_path: Path | None = None


@dataclass
class FrameSequence:
    """The frames of one sequence, in time order (``records[i].key[1]`` increases with i).

    ``load_image`` reads the image of a record; it defaults to reading ``record.image_path``
    (video files give their own decoder). ``poses`` and ``velo_to_cam`` are None when unknown.
    ``meta`` holds loader-specific extras (e.g. the calibration object, the drive folder).
    """

    name: str
    records: list[FrameRecord]
    poses: np.ndarray | None = None
    velo_to_cam: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    load_image: Callable[[FrameRecord], np.ndarray] | None = None
    load_images: Callable[[list[FrameRecord]], list[np.ndarray]] | None = None

    def __len__(self) -> int:
        return len(self.records)

    @property
    def frame_ids(self) -> list[int]:
        return [r.key[1] for r in self.records]

    def position_of(self, frame_id: int) -> int:
        """Position in ``records`` of the frame with index ``frame_id`` (KeyError when absent)."""
        for i, r in enumerate(self.records):
            if r.key[1] == frame_id:
                return i
        raise KeyError(f"sequence {self.name!r} has no frame {frame_id}")

    def frames(self, positions: list[int] | range) -> list[Frame]:
        """Decode the frames at ``positions`` (indices into ``records``)."""
        recs = [self.records[i] for i in positions]
        if self.load_images is not None:
            images = self.load_images(recs)
        else:
            reader = self.load_image or (lambda r: read_image_rgb(r.image_path))
            images = [reader(r) for r in recs]
        return [
            Frame(image=img, K=np.array(r.K, dtype=np.float64), key=r.key, timestamp=float(r.timestamp),
                  p2_offset=np.array(r.p2_offset, dtype=np.float64))
            for img, r in zip(images, recs)
        ]

    def frame(self, position: int) -> Frame:
        """Decode one frame (``position`` indexes ``records``)."""
        return self.frames([position])[0]

    def window(self, start: int, stop: int, keyframe: int | None = None) -> Window:
        """The Window of positions [start, stop); ``keyframe`` is a position inside it, or None."""
        if not 0 <= start < stop <= len(self):
            raise IndexError(f"window [{start}, {stop}) outside sequence {self.name!r} of {len(self)} frames")
        kf = None if keyframe is None else keyframe - start
        if kf is not None and not 0 <= kf < stop - start:
            raise IndexError(f"keyframe {keyframe} outside window [{start}, {stop})")
        return Window(sequence=self.name, frames=self.frames(range(start, stop)), keyframe=kf)

    def lidar_scans(self) -> dict[tuple[str, int], Path]:
        """{frame key: Velodyne .bin path} of the frames that have a scan (for the lidar backend)."""
        return {r.key: r.lidar_path for r in self.records if r.lidar_path is not None}

    def pose_of(self, position: int) -> np.ndarray | None:
        """The (4, 4) cam_i -> cam_0 pose of the frame at ``position``, or None when unknown."""
        return None if self.poses is None else self.poses[position]
