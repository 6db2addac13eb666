"""Rigid / similarity transforms as 4x4 matrices, applied to points and to KITTI boxes.

Convention (all functions of this module):
    A transform named ``a_to_b`` maps coordinates in frame a to frame b:
    ``p_b = T[:3, :3] @ p_a + T[:3, 3]`` (column vectors; metres). ``T`` is (..., 4, 4) with last
    row (0, 0, 0, 1); a scale, if any, is folded into T[:3, :3] (as ``Registration.matrix()``).
    Camera frames are KITTI's rectified camera (x right, y down, z forward). Boxes are box7
    rows ``[x, y, z, h, w, l, ry]`` (see :mod:`plot_train.geometry.boxes`).
"""

from __future__ import annotations

import numpy as np

from plot_train.geometry._check import check_shape
from plot_train.geometry.rotations import matrix_to_yaw, wrap_angle


def make_transform(R: np.ndarray, t: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """(4, 4) matrix [[scale * R, t], [0, 0, 0, 1]] from a (3, 3) rotation and (3,) translation."""
    R = check_shape("R", R, (3, 3))
    t = check_shape("t", t, (3,))
    T = np.eye(4)
    T[:3, :3] = scale * R
    T[:3, 3] = t
    return T


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply ``T`` (4, 4) to points (..., 3): ``T[:3, :3] @ p + T[:3, 3]``."""
    T = check_shape("T", T, (4, 4))
    P = check_shape("points", points, ("*", 3))
    return P @ T[:3, :3].T + T[:3, 3]


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4, 4) rigid or similarity transforms (``a_to_b`` -> ``b_to_a``).

    Uses the closed form for sR: (sR)^-1 = R^T / s, so it stays exact for rotations.
    """
    T = check_shape("T", T, ("*", 4, 4))
    A = T[..., :3, :3]
    s2 = np.einsum("...ij,...ij->...", A, A) / 3.0  # |sR|_F^2 / 3 = s^2
    A_inv = np.swapaxes(A, -1, -2) / s2[..., None, None]
    out = np.zeros_like(T)
    out[..., :3, :3] = A_inv
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", A_inv, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def transform_box7(T: np.ndarray, box7: np.ndarray) -> np.ndarray:
    """Move box7 rows (N, 7) by the rigid transform ``T`` (4, 4) from frame a to frame b.

    location' = T applied to the bottom centre; ry' = ry + yaw(T's rotation), wrapped; h, w, l
    unchanged. Exact when T's rotation is a pure yaw about +y (e.g. between two KITTI camera
    frames on flat ground, or an object's own motion); for a tilted rotation the box keeps its
    axes upright and takes the closest yaw (:func:`rotations.matrix_to_yaw`). A scale in T is
    not applied to the dimensions (use rigid transforms here).
    """
    T = check_shape("T", T, (4, 4))
    b = check_shape("box7", box7, ("*", 7))
    out = b.copy()
    out[..., 0:3] = transform_points(T, b[..., 0:3])
    out[..., 6] = wrap_angle(b[..., 6] + matrix_to_yaw(T[:3, :3]))
    return out
