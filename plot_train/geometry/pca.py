"""Yaw from the bird's-eye-view spread of object points, and robust extents along given axes.

Convention (all functions of this module):
    Frame: KITTI rectified camera, x right, y down, z forward, metres; points are (N, 3).
    Yaw ``ry`` as in :mod:`plot_train.geometry.rotations`: the object's x (length) axis points
    along (cos ry, 0, -sin ry) in the camera frame; object y = camera y; object z (width) along
    (sin ry, 0, cos ry).
"""

from __future__ import annotations

import numpy as np

from plot_train.geometry._check import check_shape
from plot_train.geometry.rotations import yaw_to_matrix


def _finite_rows(points: np.ndarray) -> np.ndarray:
    P = check_shape("points", points, ("N", 3))
    return P[np.isfinite(P).all(axis=1)]


def pca_yaw(points: np.ndarray) -> float:
    """Yaw (radians) whose length axis is the major principal axis of the points' x-z spread.

    Only x and z are used (the bird's-eye view); non-finite rows are ignored. The major axis has
    no sign, so the result is folded into [-pi/2, pi/2): the caller resolves the heading (e.g.
    from the direction of motion) by adding pi where needed. Fewer than 2 usable points, or an
    isotropic spread (no major axis), give 0.0.
    Convention: see the module docstring.
    """
    P = _finite_rows(points)
    if P.shape[0] < 2:
        return 0.0
    xz = P[:, [0, 2]] - P[:, [0, 2]].mean(axis=0)
    cov = xz.T @ xz / P.shape[0]
    evals, evecs = np.linalg.eigh(cov)  # ascending
    if evals[1] <= 0 or evals[1] - evals[0] <= 1e-12 * evals[1]:
        return 0.0
    dx, dz = evecs[:, 1]
    # Length axis (cos ry, -sin ry) in (x, z)  =>  ry = atan2(-dz, dx).
    ry = float(np.arctan2(-dz, dx))
    folded = float(np.mod(ry + np.pi / 2, np.pi) - np.pi / 2)
    return -np.pi / 2 if folded >= np.pi / 2 else folded


def robust_extents(points: np.ndarray, ry: float, low: float = 2.0,
                   high: float = 98.0) -> tuple[np.ndarray, np.ndarray]:
    """Centre and size of the points along the axes of an object with yaw ``ry``.

    The points are rotated into the object's axes (``p_obj = R_y(ry)^T p``, no translation);
    along each axis the ``low``-th and ``high``-th percentiles (0-100) bound the extent, which
    trims stray points (depth bleeding at mask edges) without a fixed margin.
    Returns:
        ``center`` (3,): camera-frame point halfway between the percentiles on every axis, i.e.
        the GEOMETRIC centre of the box (use ``boxes.center_to_bottom`` for the KITTI location).
        ``extents`` (3,): (l, h, w) metres = spans along object x (length), y (height), z (width).
        Note the order differs from KITTI dims (h, w, l).
    With no finite point both are zeros (3,). Non-finite rows are ignored.
    Convention: see the module docstring.
    """
    P = _finite_rows(points)
    if not (0.0 <= low < high <= 100.0):
        raise ValueError(f"percentiles: expected 0 <= low < high <= 100, got low={low}, high={high}")
    if P.shape[0] == 0:
        return np.zeros(3), np.zeros(3)
    R = yaw_to_matrix(float(ry))
    obj = P @ R  # rows p^T R = (R^T p)^T
    lo = np.percentile(obj, low, axis=0)
    hi = np.percentile(obj, high, axis=0)
    center = R @ ((lo + hi) / 2.0)
    return center, hi - lo
