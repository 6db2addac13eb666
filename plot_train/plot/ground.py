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
squares on its inliers (``plot_train.geometry.plane.fit_ground_plane``). With LiDAR depth the road returns are in the depth map; with monocular depth
the road is the bulk of the lower image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plot_train.geometry.plane import fit_ground_plane as fit_plane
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
    # the RANSAC with the orientation / height prior is geometry.plane's (the camera-motion ground
    # test uses the same one); its normal points down (+y): this module's points up
    fit = fit_plane(pts, band=boxes.ground_inlier, max_tilt_deg=boxes.ground_max_tilt, min_height=GROUND_MIN_DROP,
                    min_points=GROUND_MIN_INLIERS, iterations=GROUND_ITERATIONS, seed=int(rng.integers(2**31)))
    if not fit.ok:
        return None
    return GroundPlane(-fit.normal, float(fit.height), pts[fit.inliers][:, [0, 2]])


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
