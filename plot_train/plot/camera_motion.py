"""Camera motion from background trajectories (PLOT Sec. 3.2, Eq. 4).

Background tracks are lifted to 3D with the depth of each frame (bilinear on smooth depth, nearest
across depth edges: ``_geom.sample_depth``). For each frame t, Umeyama inside RANSAC aligns its points to the
reference frame r = 0, giving ``cam_to_ref[t]`` (X_ref = cam_to_ref[t] @ X_t, metres).

Masks of Eq. 4, as implemented:
    M (depth mask): depth valid (> 0) and <= ``camera.background_max_depth`` (50 m) in both frames.
    V (mutual visibility): our tracks carry bool visibility, so a point counts for the pair (t, r)
      only if visible in both frames. The appendix's 0.6 threshold is applied per track as the
      minimum fraction of the window's frames it is visible in; less persistent tracks are left out
      (if that leaves fewer than ``camera.min_common`` tracks, the threshold is dropped and logged).
Chaining: a frame sharing at least ``camera.min_common`` usable tracks with the reference is
registered to it directly (no drift); otherwise it is registered to its predecessor t-1 and
composed with t-1's pose; if that fails too, it keeps t-1's pose (flagged not ok).
RANSAC keeps moving objects that no detector masked from bending the ego-motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from plot_train.plot import _geom as G
from plot_train.plot.config import CameraConfig


@dataclass
class CameraMotion:
    """Per-frame camera poses of a window. Length rule: all arrays have length T.

    ``cam_to_ref[t]`` (4,4) maps frame t's camera coordinates to the reference (frame 0) camera;
    ``method[t]`` is "reference", "direct", "chained" or "held" (registration failed, pose of t-1).
    """

    cam_to_ref: np.ndarray
    ok: np.ndarray
    n_points: np.ndarray
    rmse: np.ndarray
    method: list[str]
    log: list[str] = field(default_factory=list)


def lift_tracks(xy: np.ndarray, vis: np.ndarray, depths: np.ndarray, K: np.ndarray):
    """Lift tracks (T,N,2) with depths (T,H,W) -> points (T,N,3) camera frame t, depth (T,N) (0 invalid)."""
    T, N = vis.shape
    pts = np.zeros((T, N, 3))
    z = np.zeros((T, N), np.float32)
    for t in range(T):
        z[t] = G.sample_depth(depths[t], xy[t])
        z[t][~vis[t]] = 0.0
        pts[t] = G.backproject(np.nan_to_num(xy[t]), z[t], K)
    return pts, z


def estimate_camera_motion(xy: np.ndarray, vis: np.ndarray, depths: np.ndarray, K: np.ndarray,
                           camera: CameraConfig, *, with_scale: bool, seed: int) -> CameraMotion:
    """Eq. 4 for every frame against frame 0.

    Args:
        xy: (T, N, 2) background track pixels (x, y); vis: (T, N) bool.
        depths: (T, H, W) metric depth, 0 invalid. K: (3,3).
        camera: the section of Eq. 4 (visibility and depth masks, RANSAC, direct vs chained).
        with_scale: Sim(3) instead of SE(3). seed: RANSAC's (per pair, derived from it).
    Returns a CameraMotion; never raises on degenerate input (poses stay identity, ok False).
    """
    T = int(vis.shape[0])
    poses = np.tile(np.eye(4), (T, 1, 1))
    ok = np.zeros(T, bool)
    ok[:1] = True
    n_pts = np.zeros(T, np.int64)
    rmse = np.zeros(T)
    method = ["reference"] + ["held"] * (T - 1)
    log: list[str] = []
    if T <= 1:
        return CameraMotion(poses, ok, n_pts, rmse, method, log)
    pts, z = lift_tracks(xy, vis, depths, K)
    valid = (z > 0) & (z <= camera.background_max_depth)
    eligible = vis.mean(0) >= camera.visibility_threshold
    if eligible.sum() < camera.min_common:
        log.append(f"camera motion: only {int(eligible.sum())} background tracks visible in >= "
                   f"{camera.visibility_threshold:.0%} of the window; visibility threshold dropped")
        eligible = np.ones_like(eligible)
    valid &= eligible[None]
    n_pts[0] = int(valid[0].sum())

    def register(a: int, b: int):
        common = valid[a] & valid[b]
        if common.sum() < 3:
            return None, int(common.sum())
        src, dst = pts[a][common], pts[b][common]
        # monocular depth noise grows with depth: weight the fit by 1 / z (a compromise: 1 / z^2, the
        # inverse variance, lets a few near points, e.g. an undetected moving car, dominate)
        w = 1.0 / np.maximum(np.minimum(src[:, 2], dst[:, 2]), 1.0)
        reg = _adaptive_ransac(src, dst, w, with_scale=with_scale, threshold=camera.ransac_threshold,
                               iterations=camera.ransac_iterations, seed=seed + 7919 * a + b)
        return reg, int(common.sum())

    for t in range(1, T):
        n_direct = int((valid[t] & valid[0]).sum())
        reg = None
        if n_direct >= camera.min_common:
            reg, _ = register(t, 0)
            if reg is not None:
                poses[t] = reg.matrix()
                method[t] = "direct"
        if reg is None:
            reg_n, n_nb = register(t, t - 1)
            if reg_n is not None and n_nb >= min(camera.min_common, 6):
                poses[t] = poses[t - 1] @ reg_n.matrix()
                method[t] = "chained"
                reg = reg_n
            else:
                poses[t] = poses[t - 1]
                log.append(f"camera motion: frame {t} could not be registered ({n_direct} tracks shared "
                           f"with the reference, {n_nb} with frame {t - 1}); pose of frame {t - 1} kept")
        if reg is not None:
            ok[t] = True
            n_pts[t] = int(reg.inliers.sum()) if reg.inliers is not None else n_direct
            rmse[t] = float(reg.rmse)
    return CameraMotion(poses, ok, n_pts, rmse, method, log)


def _adaptive_ransac(src, dst, w, *, with_scale, threshold, iterations, seed, widen=4.0, min_inliers=8):
    """RANSAC-Umeyama whose inlier threshold adapts to the depth noise.

    A fixed threshold (``camera.ransac_threshold``, 0.3 m) suits clean depth; with a monocular
    depth model's few-percent noise, points at 20 m are off by a metre and a fixed 0.3 m keeps a
    handful of inliers and an unstable fit. So: a first RANSAC with ``widen`` x the threshold, then
    the threshold becomes 3 x the median residual of that model (never below the base threshold,
    never above ``widen`` x it) and RANSAC runs again. A result with fewer than ``min_inliers``
    inliers is rejected (the caller chains through the neighbour instead).
    """
    first = G.ransac_umeyama(src, dst, w, with_scale=with_scale, threshold=widen * threshold,
                             iterations=iterations, seed=seed, min_inliers=3)
    if not first.ok:
        return None
    res = np.linalg.norm(first.apply(src) - dst, axis=1)
    th = float(np.clip(3.0 * np.median(res), threshold, widen * threshold))
    reg = G.ransac_umeyama(src, dst, w, with_scale=with_scale, threshold=th, iterations=iterations,
                           seed=seed + 1, min_inliers=3)
    if not reg.ok or reg.inliers is None or reg.inliers.sum() < min(min_inliers, len(src)):
        return None
    return reg


def ate(cam_to_ref: np.ndarray, gt_cam_to_ref: np.ndarray) -> np.ndarray:
    """Per-frame translation error (m) of estimated vs ground-truth poses, both relative to frame 0."""
    return np.linalg.norm(cam_to_ref[:, :3, 3] - gt_cam_to_ref[:, :3, 3], axis=1)
