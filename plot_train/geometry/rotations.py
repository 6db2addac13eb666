"""Rotations: KITTI yaw <-> matrix (the paper's Phi and its inverse) and small SO(3) helpers.

Convention (all functions of this module):
    Frame: KITTI rectified camera, x right, y down, z forward.
    Yaw ``ry`` is a rotation about +y in radians, wrapped to [-pi, pi). Its matrix is the KITTI
    devkit's (``readme.txt``, ``rotation_y``):

        R_y(ry) = [[ cos ry, 0, sin ry],
                   [      0, 1,      0],
                   [-sin ry, 0, cos ry]]

    applied to object-frame points (object x = length axis): ``p_cam = R_y(ry) @ p_obj + t``.
    So ry = 0 puts the object's length axis along camera +x (pointing right), and
    ry = -pi/2 along camera +z (pointing away from the camera).
    Matrices act on column vectors; batched matrices have shape (..., 3, 3).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from plot_train.geometry._check import check_shape


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles (radians) to [-pi, pi). Scalars in, Python float out; arrays keep their shape.

    Convention: pi itself maps to -pi (half-open interval, as KITTI's ry range).
    """
    arr = np.asarray(a, dtype=np.float64)
    out = np.mod(arr + np.pi, 2.0 * np.pi) - np.pi
    # mod can return exactly 2*pi for tiny negative inputs through rounding; keep [-pi, pi).
    out = np.where(out >= np.pi, out - 2.0 * np.pi, out)
    if np.ndim(a) == 0:
        return float(out)
    return out


def yaw_to_matrix(ry: np.ndarray | float) -> np.ndarray:
    """Rotation matrices about camera +y for yaw ``ry`` (radians), shape (..., 3, 3).

    Convention: see the module docstring (KITTI R_y, object length along object x).
    """
    ry = np.asarray(ry, dtype=np.float64)
    c, s = np.cos(ry), np.sin(ry)
    zero, one = np.zeros_like(ry), np.ones_like(ry)
    rows = [
        np.stack([c, zero, s], axis=-1),
        np.stack([zero, one, zero], axis=-1),
        np.stack([-s, zero, c], axis=-1),
    ]
    return np.stack(rows, axis=-2)


def matrix_to_yaw(R: np.ndarray) -> np.ndarray | float:
    """Yaw about +y (radians, [-pi, pi)) of rotation matrices ``R`` (..., 3, 3).

    Convention: inverse of :func:`yaw_to_matrix`. For a matrix that is not a pure yaw, the
    result is the yaw of the closest pure-yaw rotation in the Frobenius norm, i.e.
    ``atan2(R[0,2] - R[2,0], R[0,0] + R[2,2])``. Scalar float for a single matrix.
    """
    R = check_shape("R", R, ("*", 3, 3))
    ry = np.arctan2(R[..., 0, 2] - R[..., 2, 0], R[..., 0, 0] + R[..., 2, 2])
    return wrap_angle(ry if ry.ndim else float(ry))


def rotvec_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Axis-angle vectors (..., 3) (radians, axis in the same frame) -> rotation matrices (..., 3, 3)."""
    rotvec = check_shape("rotvec", rotvec, ("*", 3))
    flat = Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix()
    return flat.reshape(rotvec.shape[:-1] + (3, 3))


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> axis-angle vectors (..., 3), angle in [0, pi] radians."""
    R = check_shape("R", R, ("*", 3, 3))
    flat = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec()
    return flat.reshape(R.shape[:-2] + (3,))


def project_to_so3(M: np.ndarray) -> np.ndarray:
    """Closest rotation (Frobenius norm) to each 3x3 matrix ``M`` (..., 3, 3), det = +1.

    Uses the SVD with the reflection fixed through the sign of det(U V^T).
    """
    M = check_shape("M", M, ("*", 3, 3))
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0, 1.0, d)
    D = np.ones(M.shape[:-2] + (3,))
    D[..., 2] = d
    return (U * D[..., None, :]) @ Vt


def rotation_angle(R: np.ndarray) -> np.ndarray | float:
    """Geodesic angle (radians, [0, pi]) of rotation matrices (..., 3, 3).

    Use ``rotation_angle(R_a.T @ R_b)`` for the angle between two rotations.
    """
    R = check_shape("R", R, ("*", 3, 3))
    cos = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    ang = np.arccos(np.clip(cos, -1.0, 1.0))
    return float(ang) if ang.ndim == 0 else ang


def random_rotation(seed: int | np.random.Generator, size: int | None = None) -> np.ndarray:
    """Uniformly random rotation matrices (3, 3), or (size, 3, 3) when ``size`` is given."""
    rng = np.random.default_rng(seed)
    n = 1 if size is None else int(size)
    # A normalised 4D Gaussian is a uniform unit quaternion (Shoemake 1992).
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    mats = Rotation.from_quat(q).as_matrix()
    return mats[0] if size is None else mats
