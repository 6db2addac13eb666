"""Camera motion from background trajectories (PLOT Sec. 3.2, Eq. 4).

Background tracks are lifted to 3D with the depth of each frame (bilinear on smooth depth, nearest
across depth edges: ``_geom.sample_depth``; sparse LiDAR depth is filled first, by the nearest return
or over the returns' triangles, ``camera.sparse_depth``: ``pipeline.depths_for_tracks``). For each
frame t, Umeyama inside RANSAC aligns its points to the reference frame r = 0, giving
``cam_to_ref[t]`` (X_ref = cam_to_ref[t] @ X_t, metres).

Masks of Eq. 4, as implemented:
    M (depth mask): depth valid (> 0) and <= ``camera.background_max_depth`` (50 m) in both frames.
    V (mutual visibility): our tracks carry bool visibility, so a point counts for the pair (t, r)
      only if visible in both frames. With ``camera.track_visibility="window"`` the appendix's 0.6 is
      also applied per track as the minimum fraction of the window's frames it is visible in (if that
      leaves fewer than ``camera.min_common`` tracks, the threshold is dropped and logged); "pair" is
      the paper's V alone. On a forward-driving camera the road tracks leave the image within a few
      frames, so the window rule keeps mostly what moves with the camera (docs/bench/real_labels.md).
Weights and RANSAC floor follow the depth's error model (``camera.depth_noise``): 1 / z and
``ransac_threshold`` for depth whose error grows with depth (monocular), uniform weights and
``ransac_threshold_absolute`` for LiDAR's centimetres at any range ("auto": by the depth's sparsity).
The static world (``camera.static_ground``): where a ground plane is found in the frames
(:func:`plot_train.geometry.plane.fit_ground_plane`), the motion is hypothesised and scored on the
tracks that stay on it (a vehicle's points lie above the road, so traffic cannot outvote the road),
then refitted on every track that agrees. Tracks that enter an object's mask in any frame
(``camera.exclude_object_tracks``, :mod:`plot_train.plot.background`) are left out by the caller.
Chaining: a frame sharing at least ``camera.min_common`` usable tracks with the reference is
registered to it directly (no drift); otherwise it is registered to its predecessor t-1 and
composed with t-1's pose; if that fails too, it keeps t-1's pose (flagged not ok).
RANSAC keeps moving objects that no detector masked from bending the ego-motion.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from plot_train.geometry.registration import umeyama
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
                           camera: CameraConfig, *, with_scale: bool, seed: int,
                           sparse: bool) -> CameraMotion:
    """Eq. 4 for every frame against frame 0.

    Args:
        xy: (T, N, 2) background track pixels (x, y); vis: (T, N) bool.
        depths: (T, H, W) metric depth, 0 invalid. K: (3,3).
        camera: the section of Eq. 4 (visibility and depth masks, weights, the ground test, RANSAC,
            direct vs chained; module docstring).
        with_scale: Sim(3) instead of SE(3). seed: RANSAC's (per pair, derived from it).
        sparse: the depth is sparse metric depth (projected LiDAR): ``camera.depth_noise="auto"`` reads it.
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
    valid = _usable_tracks(vis, z, camera, log)
    ground = ground_tracks(pts, valid, camera, seed=seed, log=log) if camera.static_ground else None
    n_pts[0] = int(valid[0].sum())
    absolute = camera.depth_noise == "absolute" or (camera.depth_noise == "auto" and sparse)
    threshold = camera.ransac_threshold_absolute if absolute else camera.ransac_threshold

    def register(a: int, b: int):
        common = valid[a] & valid[b]  # V and M of Eq. 4: visible with usable depth in both frames
        if common.sum() < 3:
            return None, int(common.sum())
        src, dst = pts[a][common], pts[b][common]
        w = np.ones(len(src)) if absolute else _inverse_depth_weights(src, dst)
        kw = dict(with_scale=with_scale, threshold=threshold, iterations=camera.ransac_iterations,
                  seed=seed + 7919 * a + b)
        g = None if ground is None else ground[common]
        reg = None
        if g is not None and g.sum() >= GROUND_MIN_TRACKS:
            reg = _ground_ransac(src, dst, w, g, **kw)
        if reg is None:  # no ground test, or too few ground tracks agree on a motion: all tracks vote
            reg = _adaptive_ransac(src, dst, w, **kw)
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


# a pair registers on its ground tracks (``camera.static_ground``) when it shares at least this many
GROUND_MIN_TRACKS = 12


def _usable_tracks(vis: np.ndarray, z: np.ndarray, camera: CameraConfig, log: list[str]) -> np.ndarray:
    """(T, N) bool: track i counts in frame t (the M of Eq. 4, and the window rule of
    ``camera.track_visibility``: "window" keeps tracks visible in >= ``visibility_threshold`` of the
    frames; "pair" keeps every track, the pair's mutual visibility V being the only test)."""
    valid = (z > 0) & (z <= camera.background_max_depth)
    if camera.track_visibility == "pair":
        return valid
    eligible = vis.mean(0) >= camera.visibility_threshold
    if eligible.sum() < camera.min_common:
        log.append(f"camera motion: only {int(eligible.sum())} background tracks visible in >= "
                   f"{camera.visibility_threshold:.0%} of the window; visibility threshold dropped")
        eligible = np.ones_like(eligible)
    return valid & eligible[None]


def _inverse_depth_weights(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Weights 1 / z (z the nearer of the pair's depths, at least 1 m) for depth whose error grows with
    depth (monocular); 1 / z^2, the inverse variance, lets a few near points, e.g. an undetected
    moving car, dominate. Depth with an absolute error (LiDAR) gets uniform weights instead."""
    return 1.0 / np.maximum(np.minimum(src[:, 2], dst[:, 2]), 1.0)


def ground_tracks(pts: np.ndarray, valid: np.ndarray, camera: CameraConfig, *, seed: int,
                  log: list[str]) -> np.ndarray | None:
    """(N,) bool: tracks on the ground in every frame where they count (``valid`` (T, N)), each frame's
    ground plane fitted to its own points (:func:`plot_train.geometry.plane.fit_ground_plane`, within
    ``camera.ground_band`` m); None when fewer than GROUND_MIN_TRACKS are found (no ground test)."""
    from plot_train.geometry.plane import fit_ground_plane

    T, N = valid.shape
    on = np.zeros(N, bool)
    off = np.zeros(N, bool)
    for t in range(T):
        if valid[t].sum() < GROUND_MIN_TRACKS:
            continue
        plane = fit_ground_plane(pts[t][valid[t]], band=camera.ground_band, min_points=GROUND_MIN_TRACKS,
                                 seed=seed + t)
        if not plane.ok:
            continue
        near = np.zeros(N, bool)
        near[valid[t]] = plane.inliers
        on |= near
        off |= valid[t] & ~near
    ground = on & ~off
    if ground.sum() < GROUND_MIN_TRACKS:
        log.append(f"camera motion: {int(ground.sum())} ground tracks (< {GROUND_MIN_TRACKS}); no ground test")
        return None
    return ground


def _ground_ransac(src, dst, w, ground, *, with_scale, threshold, iterations, seed):
    """The static world is what the ground does: RANSAC on the ground tracks alone (a vehicle's points
    lie above the road, so a queue of traffic cannot outvote the road), then one weighted refit on
    every track within the adaptive threshold of that motion (the static points above the ground
    join). None when the ground RANSAC fails."""
    reg = _adaptive_ransac(src[ground], dst[ground], w[ground], with_scale=with_scale, threshold=threshold,
                           iterations=iterations, seed=seed)
    if reg is None:
        return None
    res = np.linalg.norm(reg.apply(src) - dst, axis=1)
    th = float(np.clip(3.0 * np.median(res[ground]), threshold, 4.0 * threshold))
    inl = res < th
    fit = umeyama(src[inl], dst[inl], w[inl], with_scale=with_scale)
    if not fit.ok:
        return dataclasses.replace(reg, inliers=_expand(reg.inliers, ground))
    return dataclasses.replace(fit, inliers=inl)


def _expand(sub: np.ndarray | None, where: np.ndarray) -> np.ndarray:
    out = np.zeros(len(where), bool)
    if sub is not None:
        out[where] = sub
    return out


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
