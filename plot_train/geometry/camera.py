"""Pinhole camera maths: projection, back-projection, depth maps to points, intrinsics edits.

Convention (all functions of this module):
    Frame: the rectified camera frame, x right, y down, z forward (optical axis), metres.
    ``K`` is the (3, 3) intrinsic matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in pixels.
    Pixel coordinates (u, v): u to the right (column), v down (row). Pixel centres sit at integer
    coordinates, so pixel (row r, column c) covers [c - 0.5, c + 0.5] x [r - 0.5, r + 0.5] and an
    image of width W spans u in [-0.5, W - 0.5] (OpenCV's convention).
    Depth is the z coordinate (not the ray length), metres; 0 or non-finite means invalid.
    For KITTI, project rectified points with ``K = P2[:, :3]`` after adding the P2 offset
    (``plot_train.data.kitti.calib.KittiCalib.p2_offset``): ``P2 @ [X; 1] = K @ (X + offset)``.
"""

from __future__ import annotations

import numpy as np

from plot_train.geometry._check import check_shape


def project_points(points_cam: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project camera-frame points (..., 3) to pixels.

    Returns ``(uv (..., 2), z (..., ))``: u = fx x / z + cx (plus skew), v = fy y / z + cy, and
    the depth z in metres. Points with z <= 0 (behind or on the camera plane) get uv = NaN; test
    ``z > 0`` before using their pixels.
    Convention: see the module docstring.
    """
    X = check_shape("points_cam", points_cam, ("*", 3))
    K = check_shape("K", K, (3, 3))
    z = X[..., 2]
    hom = X @ K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = hom[..., :2] / hom[..., 2:3]
    uv = np.where((z > 0)[..., None], uv, np.nan)
    return uv, z


def backproject(uv: np.ndarray, z: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Lift pixels (..., 2) with depths z (...,) (metres, along the optical axis) to camera points (..., 3).

    Inverse of :func:`project_points` for z > 0. Convention: see the module docstring.
    """
    uv = check_shape("uv", uv, ("*", 2))
    z = np.asarray(z, dtype=np.float64)
    if z.shape != uv.shape[:-1]:
        raise ValueError(f"z: expected shape {uv.shape[:-1]} to match uv {uv.shape}, got {z.shape}")
    K = check_shape("K", K, (3, 3))
    hom = np.concatenate([uv, np.ones(uv.shape[:-1] + (1,))], axis=-1)
    rays = hom @ np.linalg.inv(K).T  # z component is exactly 1 for a K with last row (0, 0, 1)
    return rays / rays[..., 2:3] * z[..., None]


def depth_to_points(depth: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None,
                    stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame points of the valid pixels of a depth map.

    Args:
        depth: (H, W) metres along z; 0 or non-finite is invalid and skipped.
        K: (3, 3) intrinsics of that depth map.
        mask: optional (H, W) bool; only True pixels are used.
        stride: keep every ``stride``-th row and column, starting at pixel (0, 0).
    Returns:
        ``points (N, 3)`` float64 metres in the camera frame and ``pixels (N, 2)`` int64 (u, v)
        = (column, row), in row-major order. Pixel (u, v) is lifted through its centre (u, v).
    Convention: see the module docstring.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth: expected shape (H, W), got {depth.shape}")
    K = check_shape("K", K, (3, 3))
    stride = int(stride)
    if stride < 1:
        raise ValueError(f"stride: expected an integer >= 1, got {stride}")
    valid = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != depth.shape:
            raise ValueError(f"mask: expected shape {depth.shape} like depth, got {mask.shape}")
        valid &= mask
    if stride > 1:
        sub = np.zeros_like(valid)
        sub[::stride, ::stride] = True
        valid &= sub
    v, u = np.nonzero(valid)
    z = depth[v, u].astype(np.float64)
    pixels = np.stack([u, v], axis=1).astype(np.int64)
    points = backproject(pixels.astype(np.float64), z, K)
    return points, pixels


def scale_intrinsics(K: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """Intrinsics of an image resized by factors (sx, sy) = (new_W / W, new_H / H).

    Convention: pixel centres at integer coordinates (module docstring), which is what
    ``cv2.resize`` samples: the continuous coordinate u maps to (u + 0.5) * sx - 0.5. Hence
    fx' = sx fx, skew' = sx skew, cx' = sx (cx + 0.5) - 0.5, and likewise fy', cy' with sy.
    (Code that uses cx' = sx cx is off by 0.5 (sx - 1) pixels.)
    """
    K = check_shape("K", K, (3, 3))
    if not (sx > 0 and sy > 0):
        raise ValueError(f"scale factors must be positive, got sx={sx}, sy={sy}")
    out = K.copy()
    out[0, 0] *= sx
    out[0, 1] *= sx
    out[1, 1] *= sy
    out[0, 2] = sx * (K[0, 2] + 0.5) - 0.5
    out[1, 2] = sy * (K[1, 2] + 0.5) - 0.5
    return out


def crop_intrinsics(K: np.ndarray, left: float, top: float) -> np.ndarray:
    """Intrinsics of the crop whose top-left pixel is (left, top) of the original image.

    cx' = cx - left, cy' = cy - top; focal lengths unchanged. Negative values mean padding.
    Convention: see the module docstring.
    """
    K = check_shape("K", K, (3, 3))
    out = K.copy()
    out[0, 2] -= left
    out[1, 2] -= top
    return out
