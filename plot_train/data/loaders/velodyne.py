"""Velodyne scans: KITTI ``velodyne_points/data/*.bin`` (float32 x y z reflectance) and their
projection into a camera image as sparse metric depth.

Convention: Velodyne frame x forward, y left, z up (metres); ``velo_to_cam`` (4, 4) maps it into
the camera frame (x right, y down, z forward) whose intrinsics are ``K``. A point lands on the
pixel whose centre is nearest (u, v rounded; pixel centres at integer coordinates).
"""

from __future__ import annotations

import os

import numpy as np

from plot_train.data.loaders._io import FileFormatError, require_file


def read_velodyne_bin(path: str | os.PathLike) -> np.ndarray:
    """(N, 4) float32 x y z reflectance of a KITTI Velodyne ``.bin`` file."""
    path = require_file(path, "Velodyne scan")
    raw = np.fromfile(path, dtype=np.float32)
    if raw.size % 4:
        raise FileFormatError(path, None, f"size {raw.size * 4} bytes is not a whole number of 16-byte points")
    return raw.reshape(-1, 4)


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) transform to (N, 3) points."""
    return points @ T[:3, :3].T + T[:3, 3]


def scan_to_depth(points_velo: np.ndarray, velo_to_cam: np.ndarray, K: np.ndarray, height: int, width: int,
                  min_depth: float = 0.5) -> np.ndarray:
    """Sparse (H, W) float32 depth (metres along camera z, 0 = no point) from a Velodyne scan.

    Points nearer than ``min_depth`` (behind the camera or on the car's own body) are dropped; where
    several points fall on one pixel the nearest wins (a farther point seen through a foreground
    object would be a wrong depth, since the Velodyne sits above and behind the camera).
    """
    pts = transform_points(np.asarray(velo_to_cam, np.float64), np.asarray(points_velo, np.float64)[:, :3])
    z = pts[:, 2]
    keep = z > min_depth
    pts, z = pts[keep], z[keep]
    uvw = pts @ np.asarray(K, np.float64).T
    u = np.floor(uvw[:, 0] / z + 0.5).astype(np.int64)
    v = np.floor(uvw[:, 1] / z + 0.5).astype(np.int64)
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
    u, v, z = u[inside], v[inside], z[inside]
    depth = np.zeros((height, width), np.float32)
    if z.size == 0:
        return depth
    order = np.argsort(z, kind="stable")
    pix = (v * width + u)[order]
    _, first = np.unique(pix, return_index=True)  # first occurrence in z-ascending order = nearest
    depth.reshape(-1)[pix[first]] = z[order][first].astype(np.float32)
    return depth
