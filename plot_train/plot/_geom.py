"""The geometry PLOT uses, taken from ``plot_train.geometry`` when it is there.

The geometry package is written at the same time as the labeler; until a function lands there,
the small private fallback below (same agreed signature and conventions) is used, so the labeler
runs either way. Once ``plot_train.geometry`` has everything, the fallbacks are dead code.

Convention (KITTI rectified camera): x right, y down, z forward, metres. ``ry`` is the yaw about
+y, ry = 0 points the object's l axis along +x, so the heading direction in the x-z plane is
(cos ry, -sin ry). Box7 = [x, y, z, h, w, l, ry] with (x, y, z) the bottom-face centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


# ---------------------------------------------------------------------------------- registration
@dataclass
class _Registration:
    R: np.ndarray
    t: np.ndarray
    scale: float = 1.0
    ok: bool = True
    reason: str = ""
    inliers: np.ndarray | None = None
    rmse: float = 0.0

    def apply(self, points: np.ndarray) -> np.ndarray:
        return self.scale * np.asarray(points) @ self.R.T + self.t

    def matrix(self) -> np.ndarray:
        m = np.eye(4)
        m[:3, :3] = self.scale * self.R
        m[:3, 3] = self.t
        return m


def _fail(reason: str) -> _Registration:
    return _Registration(np.eye(3), np.zeros(3), 1.0, False, reason, None, float("inf"))


def _umeyama_batch(src: np.ndarray, dst: np.ndarray, with_scale: bool):
    """Batched weighted-equal Umeyama: src, dst (B, n, 3) -> R (B,3,3), t (B,3), s (B,)."""
    mu_s = src.mean(1, keepdims=True)
    mu_d = dst.mean(1, keepdims=True)
    xs, xd = src - mu_s, dst - mu_d
    cov = np.einsum("bni,bnj->bij", xd, xs) / src.shape[1]
    U, S, Vt = np.linalg.svd(cov)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.ones((src.shape[0], 3))
    D[:, 2] = d
    R = U @ (D[:, :, None] * Vt)
    if with_scale:
        var = (xs**2).sum(2).mean(1)
        s = (S * D).sum(1) / np.maximum(var, 1e-12)
    else:
        s = np.ones(src.shape[0])
    t = mu_d[:, 0] - s[:, None] * np.einsum("bij,bj->bi", R, mu_s[:, 0])
    return R, t, s


def _fallback_umeyama(src, dst, weights=None, with_scale=False):
    src = np.asarray(src, float)
    dst = np.asarray(dst, float)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[0] < 3:
        return _fail("need >= 3 corresponding points")
    if not (np.isfinite(src).all() and np.isfinite(dst).all()):
        return _fail("non-finite points")
    w = np.ones(len(src)) if weights is None else np.asarray(weights, float)
    if w.sum() <= 0:
        return _fail("zero weights")
    w = w / w.sum()
    mu_s, mu_d = w @ src, w @ dst
    xs, xd = src - mu_s, dst - mu_d
    if np.linalg.matrix_rank(xs * np.sqrt(w)[:, None], tol=1e-6) < 2:
        return _fail("degenerate (collinear) points")
    cov = (xd * w[:, None]).T @ xs
    U, S, Vt = np.linalg.svd(cov)
    D = np.ones(3)
    D[2] = np.sign(np.linalg.det(U @ Vt)) or 1.0
    R = U @ np.diag(D) @ Vt
    s = float((S * D).sum() / max((w * (xs**2).sum(1)).sum(), 1e-12)) if with_scale else 1.0
    t = mu_d - s * R @ mu_s
    res = np.linalg.norm(dst - (s * src @ R.T + t), axis=1)
    return _Registration(R, t, s, True, "", None, float(np.sqrt((w * res**2).sum())))


def _fallback_ransac(src, dst, weights=None, with_scale=False, threshold=0.3, iterations=200, seed=0,
                     min_inliers=3):
    src = np.asarray(src, float)
    dst = np.asarray(dst, float)
    n = len(src)
    if n < 3 or src.shape != dst.shape:
        return _fail(f"only {n} correspondences (need >= 3)")
    rng = np.random.default_rng(seed)
    idx = np.stack([rng.choice(n, 3, replace=False) for _ in range(iterations)]) if n > 3 else \
        np.tile(np.arange(3), (1, 1))
    R, t, s = _umeyama_batch(src[idx], dst[idx], with_scale)
    pred = s[:, None, None] * np.einsum("bij,nj->bni", R, src) + t[:, None, :]
    err = np.linalg.norm(pred - dst[None], axis=2)
    counts = (err < threshold).sum(1)
    best = int(np.argmax(counts))
    inl = err[best] < threshold
    if inl.sum() < max(min_inliers, 3):
        return _fail(f"only {int(inl.sum())} RANSAC inliers (need {max(min_inliers, 3)})")
    reg = _fallback_umeyama(src[inl], dst[inl], None if weights is None else np.asarray(weights)[inl],
                            with_scale)
    if not reg.ok:
        return reg
    # one refinement with the refit model's inliers
    err2 = np.linalg.norm(reg.apply(src) - dst, axis=1)
    inl2 = err2 < threshold
    if inl2.sum() >= inl.sum():
        reg2 = _fallback_umeyama(src[inl2], dst[inl2], None if weights is None else np.asarray(weights)[inl2],
                                 with_scale)
        if reg2.ok:
            reg, inl = reg2, inl2
    reg.inliers = inl
    return reg


def ransac_umeyama(src, dst, weights=None, with_scale=False, threshold=0.3, iterations=200, seed=0,
                   min_inliers=3):
    """``plot_train.geometry.registration.ransac_umeyama`` (dst ~ s R src + t), or the fallback."""
    try:
        from plot_train.geometry.registration import ransac_umeyama as impl
    except ImportError:
        impl = _fallback_ransac
    return impl(src, dst, weights=weights, with_scale=with_scale, threshold=threshold,
                iterations=iterations, seed=seed, min_inliers=min_inliers)


def identity_ok() -> _Registration:
    """The exact identity registration (a frame registered to itself), ok=True, rmse 0."""
    return _Registration(np.eye(3), np.zeros(3), 1.0, True, "", None, 0.0)


def identity_registration(reason: str = "") -> _Registration:
    """An ok=False identity registration (for frames with nothing to register)."""
    return _fail(reason)


# ---------------------------------------------------------------------------------- angles
def wrap_angle(a):
    """Wrap radians to [-pi, pi)."""
    a = np.asarray(a, float)
    out = (a + np.pi) % (2 * np.pi) - np.pi
    return float(out) if out.ndim == 0 else out


def yaw_to_matrix(ry: float) -> np.ndarray:
    """Phi: rotation about camera +y by ry (KITTI): maps the object's x axis to (cos ry, 0, -sin ry)."""
    c, s = np.cos(ry), np.sin(ry)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def matrix_to_yaw(R: np.ndarray) -> float:
    """Phi^-1: the yaw of a rotation's image of the x axis, projected on the x-z plane."""
    return wrap_angle(np.arctan2(-R[2, 0], R[0, 0]))


def direction_to_ry(dx: float, dz: float) -> float:
    """KITTI ry of a heading direction (dx, dz) in the x-z plane: ry = -atan2(dz, dx)."""
    return wrap_angle(-np.arctan2(dz, dx))


def ry_to_alpha(ry: float, x: float, z: float) -> float:
    """alpha = ry - atan2(x, z), wrapped (KITTI devkit readme)."""
    try:
        from plot_train.geometry.boxes import ry_to_alpha as impl

        return float(impl(ry, x, z))
    except ImportError:
        return wrap_angle(ry - np.arctan2(x, z))


# ---------------------------------------------------------------------------------- PCA / boxes
def pca_yaw(points: np.ndarray) -> float:
    """Yaw (KITTI ry) of the major axis of the x-z spread of ``points`` (N, 3), camera frame."""
    try:
        from plot_train.geometry.pca import pca_yaw as impl

        return float(impl(points))
    except ImportError:
        xz = points[:, [0, 2]] - points[:, [0, 2]].mean(0)
        if len(xz) < 2:
            return 0.0
        w, v = np.linalg.eigh(xz.T @ xz)
        dx, dz = v[:, int(np.argmax(w))]
        return direction_to_ry(dx, dz)


def object_axes_extents(points: np.ndarray, ry: float, low: float, high: float):
    """Percentile extents of ``points`` (N,3) along the object axes of yaw ``ry``.

    Returns (center (3,) camera frame, lo (3,), hi (3,)) with lo/hi the percentiles of the
    coordinates along (object x = l axis, camera y, object z = w axis). Kept here (not
    ``geometry.pca.robust_extents``) because the box fit needs the percentiles of y apart
    (the bottom sits on the cloud's lowest points, i.e. the largest y).
    """
    R = yaw_to_matrix(ry)  # columns: object axes in camera frame
    local = points @ R  # coordinates along object x, y, z
    lo = np.percentile(local, low, axis=0)
    hi = np.percentile(local, high, axis=0)
    center = R @ ((lo + hi) / 2)
    return center, lo, hi


def box_corners(location: np.ndarray, dims: np.ndarray, ry: np.ndarray) -> np.ndarray:
    """(N,8,3) corners of box7 boxes (bottom-centre location, dims hwl, ry); geometry's order if present."""
    try:
        from plot_train.geometry.boxes import box_corners as impl

        return np.asarray(impl(location, dims, ry))
    except ImportError:
        location = np.atleast_2d(location)
        dims = np.atleast_2d(dims)
        ry = np.atleast_1d(ry)
        out = []
        for loc, (h, w, length), a in zip(location, dims, ry):
            x = np.array([1, 1, -1, -1, 1, 1, -1, -1]) * length / 2
            y = np.array([0, 0, 0, 0, -h, -h, -h, -h], float)
            z = np.array([1, -1, -1, 1, 1, -1, -1, 1]) * w / 2
            out.append(np.stack([x, y, z], 1) @ yaw_to_matrix(a).T + loc)
        return np.asarray(out).reshape(-1, 8, 3)


def box2d_from_corners(corners: np.ndarray, K: np.ndarray, width: int, height: int) -> np.ndarray:
    """(N,4) ltrb of projected corners clipped to the image (corners behind z=0.1 clamp)."""
    try:
        from plot_train.geometry.boxes import box2d_from_corners as impl

        return np.asarray(impl(corners, K, width, height), float)
    except ImportError:
        c = corners.copy()
        c[..., 2] = np.maximum(c[..., 2], 0.1)
        uvw = c @ K.T
        uv = uvw[..., :2] / uvw[..., 2:3]
        box = np.concatenate([uv.min(1), uv.max(1)], 1)
        box[:, [0, 2]] = box[:, [0, 2]].clip(0, width - 1)
        box[:, [1, 3]] = box[:, [1, 3]].clip(0, height - 1)
        return box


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


def backproject(xy: np.ndarray, z: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixels (N,2) (x=u, y=v) with depth z (N,) metres -> camera points (N,3)."""
    x = (xy[:, 0] - K[0, 2]) * z / K[0, 0]
    y = (xy[:, 1] - K[1, 2]) * z / K[1, 1]
    return np.stack([x, y, z], 1)


def project(points: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera points (N,3) -> pixels (N,2) and depth z (N,)."""
    z = points[:, 2]
    uvw = points @ K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = uvw[:, :2] / np.where(np.abs(z) < 1e-9, 1e-9, z)[:, None]
    return uv, z


def transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 (scale folded in) to (N,3) points."""
    return points @ T[:3, :3].T + T[:3, 3]


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a 4x4 similarity (works with scale folded into the 3x3 block)."""
    return np.linalg.inv(T)


# ---------------------------------------------------------------------------------- the real ones
# Where plot_train.geometry has a function, it replaces the fallback above (same contract).
try:  # pragma: no cover - depends on which geometry modules exist
    from plot_train.geometry.rotations import matrix_to_yaw as _m2y
    from plot_train.geometry.rotations import wrap_angle as _wrap
    from plot_train.geometry.rotations import yaw_to_matrix as _y2m

    def wrap_angle(a):  # noqa: F811
        """Wrap radians to [-pi, pi) (plot_train.geometry.rotations)."""
        out = _wrap(a)
        return float(out) if np.ndim(out) == 0 else out

    def yaw_to_matrix(ry: float) -> np.ndarray:  # noqa: F811
        """Phi (plot_train.geometry.rotations.yaw_to_matrix)."""
        return _y2m(ry)

    def matrix_to_yaw(R: np.ndarray) -> float:  # noqa: F811
        """Phi^-1: yaw of the closest pure-yaw rotation (plot_train.geometry.rotations)."""
        return float(_m2y(R))
except ImportError:  # pragma: no cover
    pass
