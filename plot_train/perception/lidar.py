"""The ``lidar`` depth backend: Velodyne scans projected into the camera as sparse metric depth.

The upper bound of PLOT's depth ablation and the depth of the real-video tests. A DepthEstimator
only receives a Frame, so the backend is built with the way from a frame to its scan: a mapping
``{frame.key: path to .bin}`` (``FrameSequence.lidar_scans()`` gives it) or a callable, and the
Velodyne -> camera transform, one (4, 4) matrix or one per sequence name (``frame.key[0]``).
Projection uses ``frame.K``, so frames resized with scaled intrinsics get matching depth.

Convention: depth (H, W) float32 metres along the camera z axis, 0 where no point lands; nearest
point wins per pixel (see :func:`plot_train.data.loaders.velodyne.scan_to_depth`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from plot_train.data.frames import Frame
from plot_train.data.loaders.velodyne import read_velodyne_bin, scan_to_depth
from plot_train.perception.protocols import DepthPrediction
from plot_train.perception.registry import DEPTHS, BuildContext

ScanLookup = Mapping[tuple[str, int], "str | os.PathLike"] | Callable[[tuple[str, int]], "str | os.PathLike | None"]


@DEPTHS.register
class LidarDepth:
    """DepthEstimator from Velodyne scans (see module docstring). Registry key ``lidar``.

    A frame with no scan gets an all-zero depth map only when ``missing="empty"``; by default
    (``missing="error"``) it raises KeyError naming the frame, so a wrong mapping is not silent.
    """

    name = "lidar"
    help = "Velodyne scans projected into the camera: sparse metric depth (KITTI, KITTI-360)"
    weights = ()
    needs = ("sequences",)
    monocular = False
    estimates_intrinsics = False

    def __init__(self, *, scans: ScanLookup, velo_to_cam: np.ndarray | Mapping[str, np.ndarray],
                 min_depth: float = 0.5, missing: str = "error"):
        if missing not in ("error", "empty"):
            raise ValueError(f"missing must be 'error' or 'empty', got {missing!r}")
        self._scans = scans
        self._velo_to_cam = velo_to_cam
        self.min_depth = float(min_depth)
        self.missing = missing

    @classmethod
    def from_sequences(cls, sequences, **kwargs) -> LidarDepth:
        """Build from loaders' FrameSequences (their ``lidar_scans()`` and ``velo_to_cam``)."""
        scans: dict = {}
        v2c: dict = {}
        for seq in sequences:
            if seq.velo_to_cam is None:
                raise ValueError(f"sequence {seq.name!r} has no Velodyne calibration")
            scans.update(seq.lidar_scans())
            v2c[seq.name] = seq.velo_to_cam
        return cls(scans=scans, velo_to_cam=v2c, **kwargs)

    @classmethod
    def build(cls, options: dict, context: BuildContext) -> LidarDepth:
        """From ``context.sequences``; options ``min_depth`` (metres), ``missing``."""
        try:
            return cls.from_sequences(context.sequences, **options)
        except TypeError as exc:
            raise ValueError(f"perception backend 'lidar': bad options {sorted(options)}: {exc}") from exc

    def identity(self) -> dict:
        return {"name": self.name, "min_depth": self.min_depth}

    def _scan_path(self, key: tuple[str, int]) -> Path | None:
        key = (str(key[0]), int(key[1]))
        if callable(self._scans):
            p = self._scans(key)
        else:
            p = self._scans.get(key)
        return None if p is None else Path(p)

    def _transform(self, sequence: str) -> np.ndarray:
        if isinstance(self._velo_to_cam, Mapping):
            if sequence not in self._velo_to_cam:
                raise KeyError(f"lidar depth: no Velodyne->camera calibration for sequence {sequence!r}")
            return np.asarray(self._velo_to_cam[sequence], np.float64)
        return np.asarray(self._velo_to_cam, np.float64)

    def estimate(self, frame: Frame, estimate_intrinsics: bool = False) -> DepthPrediction:
        """Sparse metric depth of ``frame`` from its scan. ``estimate_intrinsics`` is ignored (the
        LiDAR does not estimate K; the returned K is None, i.e. the given one holds)."""
        path = self._scan_path(frame.key)
        if path is None:
            if self.missing == "empty":
                return DepthPrediction(np.zeros((frame.height, frame.width), np.float32))
            raise KeyError(f"lidar depth: no Velodyne scan for frame {frame.key}")
        points = read_velodyne_bin(path)
        depth = scan_to_depth(points, self._transform(frame.key[0]), frame.K, frame.height, frame.width,
                              self.min_depth)
        return DepthPrediction(depth=depth)
