"""The geometry the labeler calls, in one namespace (``from plot_train.plot import _geom as G``).

Everything general comes from :mod:`plot_train.geometry` (its conventions: KITTI rectified camera,
x right, y down, z forward, metres; ``ry`` about +y with ry = 0 along +x, so a heading direction in
the x-z plane is (cos ry, -sin ry); box7 = [x, y, z, h, w, l, ry], bottom-face centre). What is
defined here is what only PLOT needs: scalar conveniences and depth sampling at sub-pixel track
positions.
"""

from __future__ import annotations

import numpy as np

from plot_train.geometry.boxes import box2d_from_corners, box_corners  # noqa: F401  (re-exported)
from plot_train.geometry.boxes import ry_to_alpha as _ry_to_alpha
from plot_train.geometry.camera import backproject as _backproject
from plot_train.geometry.camera import project_points
from plot_train.geometry.pca import pca_yaw as _pca_yaw
from plot_train.geometry.registration import Registration, ransac_umeyama, ransac_umeyama_batch  # noqa: F401
from plot_train.geometry.rotations import matrix_to_yaw as _matrix_to_yaw
from plot_train.geometry.rotations import wrap_angle, yaw_to_matrix  # noqa: F401  (re-exported)
from plot_train.geometry.transforms import invert_transform as invert  # noqa: F401  (re-exported)
from plot_train.geometry.transforms import transform_points


# ---------------------------------------------------------------------------------- registration
def identity_ok() -> Registration:
    """The exact identity registration (a frame registered to itself), ok=True, rmse 0."""
    return Registration(np.eye(3), np.zeros(3), 1.0, True, "", None, 0.0)


def identity_registration(reason: str = "") -> Registration:
    """An ok=False identity registration (for frames with nothing to register)."""
    return Registration.failure(reason)


# ---------------------------------------------------------------------------------- angles
def matrix_to_yaw(R: np.ndarray) -> float:
    """Phi^-1 (the paper's inverse yaw map) as a float."""
    return float(_matrix_to_yaw(R))


def direction_to_ry(dx: float, dz: float) -> float:
    """KITTI ry of a heading direction (dx, dz) in the x-z plane: ry = -atan2(dz, dx)."""
    return wrap_angle(-np.arctan2(dz, dx))


def ry_to_alpha(ry: float, x: float, z: float) -> float:
    """alpha = ry - atan2(x, z), wrapped (KITTI devkit readme)."""
    return float(_ry_to_alpha(ry, x, z))


def pca_yaw(points: np.ndarray) -> float:
    """Yaw (KITTI ry) of the major axis of the x-z spread of ``points`` (N, 3), camera frame."""
    return float(_pca_yaw(points))


# ---------------------------------------------------------------------------------- depth
def sample_depth(depth: np.ndarray, xy: np.ndarray, edge: float = 0.05) -> np.ndarray:
    """Depth (m) at sub-pixel positions ``xy`` (N,2) (x=u, y=v); 0 outside the image or invalid.

    Bilinear where the 4 surrounding pixels are valid and agree within ``edge`` (relative), else
    the nearest pixel. Bilinear alone would blend foreground and background across a silhouette
    and invent points floating between them; nearest alone is metres off on a far, slanted ground
    (one pixel row spans several metres of road at 40 m).
    """
    h, w = depth.shape
    n = len(xy)
    out = np.zeros(n, np.float32)
    if n == 0:
        return out
    finite = np.isfinite(xy).all(1) & (np.abs(xy) < 1e7).all(1)
    safe = np.where(finite[:, None], xy, -10.0)
    x, y = safe[:, 0], safe[:, 1]
    u = np.rint(x).astype(np.int64)
    v = np.rint(y).astype(np.int64)
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h) & finite
    out[inside] = depth[v[inside], u[inside]]
    x0 = np.floor(x).astype(np.int64)
    y0 = np.floor(y).astype(np.int64)
    ok4 = inside & (x0 >= 0) & (x0 + 1 < w) & (y0 >= 0) & (y0 + 1 < h)
    if ok4.any():
        i = np.flatnonzero(ok4)
        a, b = x0[i], y0[i]
        d00, d01 = depth[b, a], depth[b, a + 1]
        d10, d11 = depth[b + 1, a], depth[b + 1, a + 1]
        quad = np.stack([d00, d01, d10, d11], 1).astype(np.float64)
        lo, hi = quad.min(1), quad.max(1)
        smooth = (lo > 0) & np.isfinite(quad).all(1) & (hi - lo <= edge * np.maximum(lo, 1e-6))
        fx, fy = x[i] - a, y[i] - b
        bil = (d00 * (1 - fx) + d01 * fx) * (1 - fy) + (d10 * (1 - fx) + d11 * fx) * fy
        out[i[smooth]] = bil[smooth]
    out[~np.isfinite(out)] = 0.0
    return out


def fill_sparse_depth(depth: np.ndarray, max_px: float = 4.0) -> np.ndarray:
    """Sparse depth (e.g. projected LiDAR, 0 = none) with each empty pixel given the depth of the
    nearest filled pixel within ``max_px`` pixels (OpenCV distance transform with labels).

    For sampling depth at sub-pixel track positions only; object clouds keep the real returns.
    """
    import cv2

    valid = depth > 0
    if valid.all() or not valid.any():
        return depth
    dist, labels = cv2.distanceTransformWithLabels((~valid).astype(np.uint8), cv2.DIST_L2, 5,
                                                   labelType=cv2.DIST_LABEL_PIXEL)
    # label k (1-based) is the k-th zero pixel of the input (a valid depth pixel) in row-major order
    vals = np.concatenate([[0.0], depth[valid]]).astype(np.float32)
    out = vals[labels]
    out[dist > max_px] = 0.0
    out[valid] = depth[valid]
    return out



def interpolate_sparse_depth(depth: np.ndarray, max_edge_px: float = 12.0, max_depth_ratio: float = 1.25,
                             fallback_px: float = 4.0, where: np.ndarray | None = None) -> np.ndarray:
    """Sparse depth (H, W) metres (projected LiDAR, 0 = none) -> depth interpolated over the returns'
    triangles; for sampling depth at sub-pixel track positions (object clouds keep the real returns).

    The returns are Delaunay-triangulated in the image (OpenCV ``Subdiv2D``, 3x faster than scipy's
    Qhull on the pixel lattice of a projected scan) and the triangles rasterised
    (:func:`_rasterise`). Inside a triangle the
    *inverse* depth is interpolated linearly: 1/z is linear in (u, v) on any plane, so a planar patch
    (the road between two LiDAR rings) gets its exact depth where nearest-return filling steps from
    ring to ring. A triangle bridges an object edge when it is long or spans two surfaces, so one is
    used only if its longest edge is <= ``max_edge_px`` and its vertices' max / min depth is <=
    ``max_depth_ratio``. Pixels in no usable triangle take the nearest return within ``fallback_px``
    (:func:`fill_sparse_depth`); the returns keep their own depth. ``where`` (H, W) bool: interpolate
    only these pixels (e.g. around the tracked positions; the others keep the nearest return).
    """
    import cv2

    valid = depth > 0
    base = fill_sparse_depth(depth, fallback_px)
    if valid.sum() < 3 or valid.all():
        return base
    h, w = depth.shape
    v, u = np.nonzero(valid)
    sub = cv2.Subdiv2D((-1, -1, w + 2, h + 2))
    sub.insert(np.column_stack([u, v]).astype(np.float32))
    corners = np.asarray(sub.getTriangleList(), np.float64).reshape(-1, 3, 2)  # the returns' pixels
    # Subdiv2D's triangles that touch its three virtual outer vertices lie outside the image: dropped
    inside_img = ((corners >= 0) & (corners < [w, h])).all((1, 2))
    corners = corners[inside_img]
    if not len(corners):
        return base
    cu, cw = np.rint(corners[..., 0]).astype(np.int64), np.rint(corners[..., 1]).astype(np.int64)
    inv = 1.0 / depth[cw, cu].astype(np.float64)  # (m, 3)
    edge = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(1)
    usable = (edge <= max_edge_px) & (inv.max(1) <= max_depth_ratio * inv.min(1))
    todo = ~valid if where is None else (~valid & where)
    px, py, value = _rasterise(corners[usable], inv[usable], todo)
    out = base.copy()
    out[py, px] = (1.0 / value).astype(out.dtype)
    return out


def _rasterise(corners: np.ndarray, inv: np.ndarray, todo: np.ndarray):
    """Pixels (x, y) of ``todo`` (H, W) inside the triangles ``corners`` (m, 3, 2) px, with the inverse
    depth ``inv`` (m, 3) interpolated there (barycentric). Each triangle's bounding box is scanned
    (LiDAR triangles span a few pixels), all at once."""
    h, w = todo.shape
    lo = np.clip(np.floor(corners.min(1)), 0, [w - 1, h - 1]).astype(np.int64)
    hi = np.clip(np.ceil(corners.max(1)), 0, [w - 1, h - 1]).astype(np.int64)
    size = hi - lo + 1
    n = size[:, 0] * size[:, 1]
    tri = np.repeat(np.arange(len(corners)), n)
    off = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
    px = lo[tri, 0] + off % size[tri, 0]
    py = lo[tri, 1] + off // size[tri, 0]
    keep = todo[py, px]
    tri, px, py = tri[keep], px[keep], py[keep]
    p0 = corners[tri, 0]
    e1, e2 = corners[tri, 1] - p0, corners[tri, 2] - p0
    rx, ry = px - p0[:, 0], py - p0[:, 1]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    good = np.abs(det) > 1e-12  # collinear returns (one ring) make no triangle
    det = np.where(good, det, 1.0)
    l1 = (rx * e2[:, 1] - ry * e2[:, 0]) / det
    l2 = (e1[:, 0] * ry - e1[:, 1] * rx) / det
    eps = 1e-9
    inside = good & (l1 >= -eps) & (l2 >= -eps) & (l1 + l2 <= 1 + eps)
    tri, px, py, l1, l2 = tri[inside], px[inside], py[inside], l1[inside], l2[inside]
    value = (1.0 - l1 - l2) * inv[tri, 0] + l1 * inv[tri, 1] + l2 * inv[tri, 2]
    return px, py, value


def backproject(xy: np.ndarray, z: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixels (N,2) (x=u, y=v) with depth z (N,) metres -> camera points (N,3)."""
    return _backproject(xy, z, K)


def project(points: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera points (N,3) -> pixels (N,2) (NaN behind the camera) and depth z (N,)."""
    return project_points(points, K)


def transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 (scale folded in) to (N,3) points."""
    return transform_points(T, points)
