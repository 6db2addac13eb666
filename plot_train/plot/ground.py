"""The road under each frame: a ground plane fitted to the frame's background depth.

Box bottoms sit on the cloud's lowest points (boxes.py), which are too high wherever the lowest
part of an object is not in its cloud: a 2D box that cuts the wheels, LiDAR that misses the sills,
an eroded mask. With ``boxes.ground_bottom`` the bottom goes down to the road instead; this module
says where the road is.

Convention: KITTI camera of the frame (x right, y down, z forward, metres). The plane is
``normal . p + offset = 0`` with ``normal`` unit and pointing up (normal[1] < 0), so a point's
height above the road is ``-(normal . p + offset)``.

The fit: pixels with valid depth outside every instance mask (objects are not road), lifted with K,
kept when they lie at least ``GROUND_MIN_DROP`` below the camera (the road is below the camera; this
drops most facades and the sky); a seeded RANSAC over planes whose normal is within
``boxes.ground_max_tilt`` of the camera's up axis (a near-horizontal road: walls and parked car
flanks are never the hypothesis), inliers within ``boxes.ground_inlier`` metres, refined by least
squares on its inliers. With LiDAR depth the road returns are in the depth map; with monocular depth
the road is the bulk of the lower image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plot_train.plot import _geom as G
from plot_train.plot.config import BoxConfig

GROUND_MIN_DROP = 0.5  # m; candidate road points lie at least this far below the camera centre
GROUND_MAX_DEPTH = 60.0  # m; deeper pixels are left out (monocular depth is poor there)
GROUND_SAMPLES = 4000  # candidate points kept per frame (seeded subsample)
GROUND_ITERATIONS = 200  # RANSAC hypotheses per frame
GROUND_MIN_INLIERS = 50  # fewer inliers: no plane for this frame


@dataclass(frozen=True)
class GroundPlane:
    """A frame's road plane (module docstring) and its inliers' (x, z) (n, 2), camera frame, metres."""

    normal: np.ndarray
    offset: float
    support_xz: np.ndarray

    def y_at(self, x: float, z: float) -> float:
        """Camera y (m, down) of the plane at camera (x, z)."""
        n = self.normal
        return float(-(self.offset + n[0] * x + n[2] * z) / n[1])

    def support(self, x: float, z: float, radius: float) -> int:
        """How many of the plane's inliers lie within ``radius`` m (in x-z) of (x, z)."""
        d2 = (self.support_xz[:, 0] - x) ** 2 + (self.support_xz[:, 1] - z) ** 2
        return int((d2 <= radius * radius).sum())


def fit_ground_plane(depth: np.ndarray, objects: np.ndarray, K: np.ndarray, boxes: BoxConfig,
                     rng: np.random.Generator) -> GroundPlane | None:
    """The road plane of one frame (module docstring), or None when too little of it is seen.

    ``depth`` (H, W) metres (0 = invalid), ``objects`` (H, W) bool: pixels of any instance mask,
    ``K`` (3, 3) pixels. Camera frame of the frame, metres.
    """
    v, u = np.nonzero((depth > 0) & (depth < GROUND_MAX_DEPTH) & ~objects)
    if len(u) < GROUND_MIN_INLIERS:
        return None
    pts = G.backproject(np.stack([u, v], 1).astype(float), depth[v, u].astype(float), K)
    pts = pts[pts[:, 1] > GROUND_MIN_DROP]
    if len(pts) < GROUND_MIN_INLIERS:
        return None
    if len(pts) > GROUND_SAMPLES:
        pts = pts[rng.choice(len(pts), GROUND_SAMPLES, replace=False)]
    best = _ransac(pts, boxes, rng)
    if best is None:
        return None
    inl = np.abs(pts @ best[:3] + best[3]) <= boxes.ground_inlier
    if inl.sum() < GROUND_MIN_INLIERS:
        return None
    normal, offset = _least_squares_plane(pts[inl])
    if np.degrees(np.arccos(np.clip(-normal[1], -1, 1))) > boxes.ground_max_tilt:
        return None
    inl = np.abs(pts @ normal + offset) <= boxes.ground_inlier
    return GroundPlane(normal, offset, pts[inl][:, [0, 2]])


def _ransac(pts: np.ndarray, boxes: BoxConfig, rng: np.random.Generator) -> np.ndarray | None:
    """(4,) the near-horizontal plane (n, d) with the most inliers among seeded 3-point hypotheses."""
    tri = pts[rng.integers(0, len(pts), (GROUND_ITERATIONS, 3))]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-9
    n = n[ok] / norm[ok, None]
    n *= -np.sign(n[:, 1:2] + 1e-12)  # point up (camera -y)
    tilt = np.degrees(np.arccos(np.clip(-n[:, 1], -1, 1)))
    keep = tilt <= boxes.ground_max_tilt
    if not keep.any():
        return None
    n, p0 = n[keep], tri[ok][keep, 0]
    d = -(n * p0).sum(1)
    counts = (np.abs(pts @ n.T + d) <= boxes.ground_inlier).sum(0)
    k = int(np.argmax(counts))
    return np.concatenate([n[k], [d[k]]])


def _least_squares_plane(pts: np.ndarray) -> tuple[np.ndarray, float]:
    """(unit normal pointing up, offset) of the total-least-squares plane through ``pts`` (n, 3)."""
    c = pts.mean(0)
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    n = vt[-1]
    if n[1] > 0:
        n = -n
    return n, float(-n @ c)


def frame_ground_planes(depths: np.ndarray, instances, K: np.ndarray, boxes: BoxConfig,
                        seed: int) -> dict[int, GroundPlane]:
    """{window index: GroundPlane} of the frames where one is found; ``depths`` (T, H, W) metres,
    ``instances`` the frames' Instances (their masks are left out), K (3, 3). Seeded by ``seed``."""
    rng = np.random.default_rng(seed + 7919)
    out = {}
    for t, d in enumerate(depths):
        masks = instances[t].masks
        objects = masks.any(0) if len(masks) else np.zeros(d.shape, bool)
        plane = fit_ground_plane(d, objects, K, boxes, rng)
        if plane is not None:
            out[t] = plane
    return out
