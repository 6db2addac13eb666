"""Object registration, world trajectories, motion state and yaw (PLOT Eq. 5-7).

Convention: camera frames are KITTI rectified (x right, y down, z forward, metres). The window's
world frame is the reference camera (frame 0): ``cam_to_ref[t]`` maps camera t to it. An object
registration ``t -> r`` maps the object's points in camera t onto the same points in camera r
(it contains ego-motion and object motion). ``ry`` is KITTI's yaw about +y (ry = 0 along +x); a
heading direction (dx, dz) has ry = -atan2(dz, dx).

Yaw (``moving_displacement`` and the other switches named here are fields of the config's ``motion``
section):
    moving objects (world displacement > ``moving_displacement``): from the direction of the world
    trajectory, fitted locally over +-``yaw_smoothing_frames`` frames (least-squares line through
    the world centres, oriented by time), then into each camera by Eq. 7:
    theta_t = Phi^-1(R_c^t^T Phi(theta_world)).
    static objects: the axis of the fused cloud (``static_yaw``: PCA major axis, ``_geom.pca_yaw``,
    or the L-shape fit ``lshape_fit``, whose rectangle sides sit at the ``lshape_trim`` percentiles),
    in the object's reference camera, taken to the world and back to each frame by Eq. 7. With
    ``face_axis`` (a project addition, issue 14) the visible faces then settle which of the axis
    and its normal is the length (``face_axis``): a side longer than the class's width
    (``face_max_width``) is the length; a thin cloud no wider than that is a back or front face,
    across the heading, so its normal is the length; a compact cloud is ambiguous and, with
    ``axis_tie_cue``, takes of its two axes the one nearer the object's own creep (``creep_cue``:
    a consistent displacement under ``moving_displacement``, ``creep_heading``), else nearer the
    ego's travel; the cue never overrides a clear side or a face. An axis is not a heading:
    with ``resolve_static_flip`` the heading is chosen to point along the object's creep where it
    creeps along its axis (within 30 deg), else the heading (median over its
    frames) of the first moving object of the same class whose axis is within 30 deg, else along the
    ego camera's travel (or its +z axis when it stands still). Parked cars facing the other way keep
    a 180 deg error: the IoU-based AP is blind to it, AOS is not. With ``static_shape_cue`` (off by
    default, a project addition the paper does not have) a car's own shape decides first, where it
    is clear (``car_rear_score``): the roof sits behind the box centre and the rear end stands
    taller than the hood, so the end the cloud rises at is the back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plot_train.geometry.pca import robust_extents
from plot_train.plot import _geom as G


@dataclass
class ObjectPoints:
    """Tracked points of one object: positions (T, n, 3) in each camera, valid (T, n) bool."""

    points: np.ndarray
    valid: np.ndarray


def object_points(track_query_idx: np.ndarray, xy: np.ndarray, vis: np.ndarray, depths: np.ndarray,
                  K: np.ndarray, masks_at: dict[int, np.ndarray]) -> ObjectPoints:
    """Lift an object's tracked queries with depth (all depths: object motion has no 50 m cap).

    A point counts at frame t if visible, with valid depth and, where the object has a matched
    predicted mask at t (``masks_at[t]``), inside that mask (tracks drifting off the object are cut).
    """
    T = xy.shape[0]
    n = len(track_query_idx)
    pts = np.zeros((T, n, 3))
    valid = np.zeros((T, n), bool)
    for t in range(T):
        p = xy[t, track_query_idx]
        v = vis[t, track_query_idx].copy()
        z = G.sample_depth(depths[t], p)
        v &= z > 0
        if t in masks_at:
            m = masks_at[t]
            h, w = m.shape
            u = np.clip(np.rint(p[:, 0]).astype(int), 0, w - 1)
            r = np.clip(np.rint(p[:, 1]).astype(int), 0, h - 1)
            v &= m[r, u]
        pts[t] = G.backproject(np.nan_to_num(p), z, K)
        valid[t] = v
    return ObjectPoints(pts, valid)


def register_object_pairs(op: ObjectPoints, pairs: list[tuple[int, int]], seeds: list[int], *, with_scale: bool,
                          threshold: float, iterations: int, min_common: int, yaw_only: bool) -> list:
    """Eq. 6: registrations of one object's tracked points from camera t to camera r, per pair.

    The identity for t == r; a failed (ok=False) identity where the two frames share fewer than
    ``min_common`` valid points; else RANSAC-Umeyama (threshold in metres, ``seeds[i]`` for pair
    i), all pairs batched in one ``ransac_umeyama_batch`` call. ``yaw_only``: keep only the
    rotation about camera y (see ``_to_yaw_only``).
    """
    out: list = [None] * len(pairs)
    todo, data = [], []
    for i, (t, r) in enumerate(pairs):
        if t == r:
            out[i] = G.identity_ok()
            continue
        common = op.valid[t] & op.valid[r]
        if common.sum() < max(3, min_common):
            out[i] = G.identity_registration(f"only {int(common.sum())} tracked points shared by frames {t} and {r}")
            continue
        todo.append(i)
        data.append((op.points[t][common], op.points[r][common]))
    regs = G.ransac_umeyama_batch(data, with_scale=with_scale, threshold=threshold, iterations=iterations,
                                  seeds=[seeds[i] for i in todo], min_inliers=max(3, min_common // 2)) if todo else []
    for i, (src, dst), reg in zip(todo, data, regs):
        out[i] = _to_yaw_only(reg, src, dst) if reg.ok and yaw_only else reg
    return out


class _YawReg:
    """A registration restricted to a rotation about the camera's y axis plus a translation."""

    def __init__(self, R, t, s, rmse, inliers):
        self.R, self.t, self.scale, self.rmse, self.inliers, self.ok, self.reason = R, t, s, rmse, inliers, True, ""

    def apply(self, points):
        return self.scale * np.asarray(points) @ self.R.T + self.t

    def matrix(self):
        m = np.eye(4)
        m[:3, :3] = self.scale * self.R
        m[:3, 3] = self.t
        return m


def _to_yaw_only(reg, src, dst):
    """Project a registration onto yaw + translation (4-DoF), refit t on its inliers.

    Cars and pedestrians move on the ground and a driving camera mostly yaws; noisy depth on a
    small object patch otherwise gives pitch / roll that smear the fused cloud vertically.
    """
    inl = reg.inliers if reg.inliers is not None and reg.inliers.sum() >= 3 else np.ones(len(src), bool)
    R = G.yaw_to_matrix(G.matrix_to_yaw(reg.R))
    s = float(reg.scale)
    t = (dst[inl] - s * src[inl] @ R.T).mean(0)
    res = np.linalg.norm(dst[inl] - (s * src[inl] @ R.T + t), axis=1)
    return _YawReg(R, t, s, float(np.sqrt((res ** 2).mean())), inl)


def robust_endpoint_displacement(world: dict[int, np.ndarray], k: int = 3) -> float:
    """Distance (m) between the median world position of the first k and of the last k frames."""
    fr = sorted(world)
    if len(fr) < 2:
        return 0.0
    k = max(1, min(k, len(fr) // 2))
    a = np.median([world[t] for t in fr[:k]], 0)
    b = np.median([world[t] for t in fr[-k:]], 0)
    return float(np.linalg.norm((b - a)[[0, 2]]))  # on the ground plane (x-z)


def trajectory_yaw_world(world: dict[int, np.ndarray], half: int) -> dict[int, float]:
    """Per-frame heading (KITTI ry in the world = reference camera frame) from a local line fit."""
    fr = np.array(sorted(world))
    xz = np.array([world[t][[0, 2]] for t in fr])
    out = {}
    for t in fr:
        sel = np.abs(fr - t) <= half
        if sel.sum() < 2:
            sel = np.ones_like(sel)
        ts = fr[sel].astype(float)
        pts = xz[sel]
        # least-squares velocity (slope over time) in x and z
        tc = ts - ts.mean()
        denom = (tc**2).sum()
        if denom <= 0:
            continue
        vel = (tc[:, None] * (pts - pts.mean(0))).sum(0) / denom
        if np.linalg.norm(vel) < 1e-6:
            continue
        out[int(t)] = G.direction_to_ry(vel[0], vel[1])
    if not out:
        d = xz[-1] - xz[0]
        out = {int(t): G.direction_to_ry(d[0], d[1]) for t in fr}
    # frames without their own estimate take the nearest one
    for t in fr:
        if int(t) not in out:
            near = min(out, key=lambda s: abs(s - t))
            out[int(t)] = out[near]
    return out


def yaw_world_to_camera(ry_world: float, cam_to_ref_t: np.ndarray) -> float:
    """Eq. 7: theta_t = Phi^-1(R_c^t^T Phi(theta_ref)), R_c^t the rotation of camera t -> reference."""
    R = cam_to_ref_t[:3, :3]
    R = R / np.cbrt(max(np.linalg.det(R), 1e-12))  # drop a Sim(3) scale
    return G.matrix_to_yaw(R.T @ G.yaw_to_matrix(ry_world))


def yaw_camera_to_world(ry_cam: float, cam_to_ref_t: np.ndarray) -> float:
    """Inverse of Eq. 7: a yaw in camera t -> yaw in the reference camera."""
    R = cam_to_ref_t[:3, :3]
    R = R / np.cbrt(max(np.linalg.det(R), 1e-12))
    return G.matrix_to_yaw(R @ G.yaw_to_matrix(ry_cam))


def resolve_flip(ry_world: float, reference_ry: float | None) -> float:
    """Of ry and ry + pi, the heading closer to ``reference_ry`` (unchanged if None)."""
    if reference_ry is None:
        return ry_world
    d = G.wrap_angle(ry_world - reference_ry)
    return G.wrap_angle(ry_world + np.pi) if abs(d) > np.pi / 2 else ry_world


# car_rear_score reads the cloud's height profile along its axis: the 90th-percentile height in each
# of PROFILE_BINS bins of the 2-98 % length (bins with < MIN_BIN_POINTS points are skipped), so the
# density of the points (a near end face seen head-on holds most of them) cannot move it. Each cue
# is divided by the size it reaches on a clear car cloud (the synthetic world's cars: roof centre
# 0.07-0.10 l behind the box centre, rear quarter 0.3-0.45 h taller than the front quarter), so
# that the two add on one scale.
PROFILE_BINS = 12
MIN_BIN_POINTS = 3
ROOF_OFFSET_UNIT = 0.025  # fraction of the box length
END_HEIGHT_UNIT = 0.1  # fraction of the box height
END_BINS = 3  # bins at each end compared for END_HEIGHT (a quarter of the length)
MIN_PROFILE_CONTRAST = 0.25  # the profile's range over the cloud's 2-98 % height, below which no cue


def car_rear_score(points: np.ndarray, ry: float) -> float:
    """How much the ``ry`` end of a car's cloud looks like its back: > 0 the back, < 0 the front.

    ``points`` (N, 3): the object's fused cloud in a camera frame (KITTI rectified: y down, metres);
    ``ry``: its yaw axis in that frame (radians; ry = -atan2(dz, dx), so the ``ry`` end lies along
    (cos ry, -sin ry) in x-z). From the height profile along the axis (see the module constants),
    two cues in units of their size on a clear car, summed:
      roof: the centre of the profile's top 30 % (the roof), relative to the middle of the length
        (a car's roof sits behind its centre: the hood is longer than the rear overhang);
      ends: the mean profile height of the quarter at the ``ry`` end minus that at the other end,
        over the cloud's 2-98 % height (a hood is low; a rear end carries the cabin's back or a
        tall tailgate).
    A profile whose range is under ``MIN_PROFILE_CONTRAST`` of the height (a box, a flat or smeared
    cloud), a too sparse cloud and non-finite input score 0 (non-finite points are dropped first);
    a symmetric cloud about 0. Use it with a margin
    (``PlotConfig.motion.shape_cue_margin``).
    """
    pts = np.asarray(points, float)
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.isfinite(ry):
        return 0.0
    pts = pts[np.isfinite(pts).all(1)]
    if len(pts) < PROFILE_BINS * MIN_BIN_POINTS:
        return 0.0
    along = pts[:, 0] * np.cos(ry) - pts[:, 2] * np.sin(ry)
    height = -pts[:, 1]
    lo, hi = np.percentile(along, [2, 98])
    if not hi > lo:
        return 0.0
    k = np.clip(((along - lo) / (hi - lo) * PROFILE_BINS).astype(int), 0, PROFILE_BINS - 1)
    inside = (along >= lo) & (along <= hi)
    profile = np.full(PROFILE_BINS, np.nan)
    for b in range(PROFILE_BINS):
        hb = height[inside & (k == b)]
        if len(hb) >= MIN_BIN_POINTS:
            profile[b] = np.percentile(hb, 90)
    seen = np.isfinite(profile)
    if seen.sum() < PROFILE_BINS // 2:
        return 0.0
    p_lo, p_hi = np.nanmin(profile), np.nanmax(profile)
    h_lo, h_hi = np.percentile(height, [2, 98])
    if not h_hi > h_lo or p_hi - p_lo < MIN_PROFILE_CONTRAST * (h_hi - h_lo):
        return 0.0  # no roof standing above a hood: a box, a flat or a smeared cloud
    centres = (np.arange(PROFILE_BINS) + 0.5) / PROFILE_BINS - 0.5  # fraction of the length, + = ry end
    score = 0.0
    roof = seen & (profile >= p_lo + 0.7 * (p_hi - p_lo))
    score += centres[roof].mean() / ROOF_OFFSET_UNIT
    at_ry_end, at_other_end = profile[-END_BINS:], profile[:END_BINS]
    if np.isfinite(at_ry_end).any() and np.isfinite(at_other_end).any():
        score += (np.nanmean(at_ry_end) - np.nanmean(at_other_end)) / (h_hi - h_lo) / END_HEIGHT_UNIT
    return float(score) if np.isfinite(score) else 0.0


def ego_heading(cam_to_ref: np.ndarray) -> float:
    """World heading (ry) of the camera's travel, or of its +z axis when it moved < 1 m."""
    d = cam_to_ref[-1][:3, 3] - cam_to_ref[0][:3, 3]
    if np.linalg.norm(d[[0, 2]]) >= 1.0:
        return G.direction_to_ry(d[0], d[2])
    fwd = cam_to_ref[-1][:3, 2]
    return G.direction_to_ry(fwd[0], fwd[2])


@dataclass(frozen=True)
class LShapeFit:
    """The BEV rectangle of ``lshape_fit``: yaw ``ry`` of its length axis (KITTI, folded to
    [-pi/2, pi/2)), its trimmed ``length`` >= ``width`` (m, x-z plane) and ``on_sides``, the share of
    the points within 2 ``d0`` or 3 % of its size of a side (near 1 for a clean L or a clean face)."""

    ry: float
    length: float
    width: float
    on_sides: float


LSHAPE_TIE = 0.01  # relative closeness score within which lshape_fit's candidate axes tie


def lshape_fit(points: np.ndarray, steps: int = 90, max_points: int = 1500, seed: int = 0, d0: float = 0.05,
               trim: float = 0.0) -> LShapeFit:
    """The BEV rectangle that best hugs the points (camera frame (N, 3), metres; x and z are used).

    L-shape fitting with the closeness criterion (Zhang et al., "Efficient L-Shape Fitting for
    Vehicle Detection Using Laser Scanners", IV 2017): for candidate axes every 90/``steps``
    degrees, each point's distance d to the nearest side of the rectangle scores 1 / max(d, ``d0``);
    the best-scoring axes win, the longer side being the length axis. Unlike PCA it is not pulled
    off axis by an L-shaped cloud (a back face plus part of one side, the usual view of a parked
    car); unlike the least-area rectangle it is not flat for such clouds.
    ``trim`` (percent, 0 <= trim < 50): the rectangle's sides sit at the ``trim`` and 100 - ``trim``
    percentiles along each candidate axis instead of the min and max, and d is the distance to the
    nearer side line, inside or out. With min / max (``trim`` = 0, the paper's criterion) one stray
    point (depth bleeding past a mask edge, a return of the ground or of a neighbour) pushes a side
    off the cloud: the true axis then scores no better than others and the spans (so length and
    width) are the stray point's; trimmed sides stay on the faces. With ``trim`` > 0 the axes
    whose score is within ``LSHAPE_TIE`` of the best tie (points nearer than ``d0`` all score
    alike, so a short clean face ties over a few degrees) and the one with the least mean squared
    distance to the sides (capped at 2 ``d0``) wins.
    Fewer than 3 finite points: ry 0, zero sizes and on_sides 0.
    """
    if not 0.0 <= trim < 50.0:
        raise ValueError(f"lshape_fit: trim must be a percentile in [0, 50), got {trim!r}")
    xz = np.asarray(points, float)[:, [0, 2]]
    xz = xz[np.isfinite(xz).all(1)]
    if len(xz) < 3:
        return LShapeFit(0.0, 0.0, 0.0, 0.0)
    if len(xz) > max_points:
        xz = xz[np.random.default_rng(seed).choice(len(xz), max_points, replace=False)]
    th = np.arange(steps) * (np.pi / 2) / steps
    c, s = np.cos(th), np.sin(th)
    a = xz[None, :, 0] * c[:, None] + xz[None, :, 1] * s[:, None]  # along (c, s)
    b = -xz[None, :, 0] * s[:, None] + xz[None, :, 1] * c[:, None]  # along (-s, c)
    if trim > 0:
        amin, amax = (q[:, None] for q in np.percentile(a, [trim, 100.0 - trim], axis=1))
        bmin, bmax = (q[:, None] for q in np.percentile(b, [trim, 100.0 - trim], axis=1))
    else:
        amin, amax = a.min(1, keepdims=True), a.max(1, keepdims=True)
        bmin, bmax = b.min(1, keepdims=True), b.max(1, keepdims=True)
    da = np.minimum(np.abs(amax - a), np.abs(a - amin))
    db = np.minimum(np.abs(bmax - b), np.abs(b - bmin))
    dist = np.minimum(da, db)
    score = (1.0 / np.maximum(dist, d0)).sum(1)
    if trim > 0:
        # Points closer than d0 all score the same, so a short clean face ties over a few degrees
        # (atan(2 d0 / its length)); of the axes within LSHAPE_TIE of the best, the least-squares one,
        # distances capped at 2 d0 so that the stray points the trim left out weigh alike on all axes.
        tied = np.flatnonzero(score >= (1.0 - LSHAPE_TIE) * score.max())
        k = int(tied[np.argmin((np.minimum(dist[tied], 2 * d0) ** 2).mean(1))])
    else:
        k = int(np.argmax(score))  # the published criterion as it is
    span_a, span_b = float(amax[k, 0] - amin[k, 0]), float(bmax[k, 0] - bmin[k, 0])
    dx, dz = (c[k], s[k]) if span_a >= span_b else (-s[k], c[k])
    near = float((dist[k] < max(2 * d0, 0.03 * max(span_a, span_b))).mean())
    return LShapeFit(_fold(G.direction_to_ry(dx, dz)), max(span_a, span_b), min(span_a, span_b), near)


def lshape_yaw(points: np.ndarray, steps: int = 90, max_points: int = 1500, seed: int = 0,
               d0: float = 0.05, return_fit: bool = False, trim: float = 0.0):
    """Yaw (KITTI ry, folded to [-pi/2, pi/2)) of ``lshape_fit``'s rectangle; with ``return_fit``
    (ry, on_sides). Arguments as ``lshape_fit``."""
    fit = lshape_fit(points, steps=steps, max_points=max_points, seed=seed, d0=d0, trim=trim)
    return (fit.ry, fit.on_sides) if return_fit else fit.ry


# The face rule's spans: the percentiles the box fit measures a cloud's extents with by default
# (BoxConfig.extent_low / extent_high), so "longer than a car's width" agrees with the box's length.
FACE_SPAN_PERCENTILES = (5.0, 95.0)


def face_axis(points: np.ndarray, ry: float, max_width: float, max_depth_ratio: float) -> tuple[float, str]:
    """Which of the axis ``ry`` and its normal is the length axis of a cloud, by its visible faces.

    ``points`` (N, 3) camera frame, metres; ``ry`` a folded yaw axis of the cloud (from PCA or the
    L-shape fit), same frame. The spans along ``ry`` and across it (x-z plane, 5-95th percentiles)
    decide, with ``long`` >= ``short`` the two spans:
      ``"clear"``: ``long`` > ``max_width`` (m, the class's widest width): a side face is seen (alone
        or as an L), and a side is the length: the axis along ``long``;
      ``"face"``: otherwise, when ``short`` <= ``max_depth_ratio`` * ``long``: one thin face no
        wider than the object, its back or front (a car seen from straight behind, whose glass
        lets the LiDAR through): the face is across the heading, the axis is its normal;
      ``"ambiguous"``: otherwise (a compact blob, a far or sparse cloud): the geometry cannot tell
        the length from the width; ``ry`` is returned unchanged and the caller picks one of the two
        axes by another cue (``nearer_axis``).
    Returns (folded ry, kind). Fewer than 3 finite points: (``ry``, ``"ambiguous"``).
    """
    pts = np.asarray(points, float)
    pts = pts[np.isfinite(pts).all(1)]
    if len(pts) < 3:
        return _fold(ry), "ambiguous"
    _, ext = robust_extents(pts, ry, *FACE_SPAN_PERCENTILES)
    along, across = float(ext[0]), float(ext[2])
    long_ry, short_ry = (ry, ry + np.pi / 2) if along >= across else (ry + np.pi / 2, ry)
    long, short = max(along, across), min(along, across)
    if long > max_width:
        return _fold(long_ry), "clear"
    if short <= max_depth_ratio * long:
        return _fold(short_ry), "face"
    return _fold(ry), "ambiguous"


def nearer_axis(ry: float, cue_ry: float) -> float:
    """Of the folded axis ``ry`` and its normal (ry + pi/2), the one nearer to ``cue_ry`` modulo pi
    (radians, one frame); folded."""
    d = abs(G.wrap_angle(2 * (ry - cue_ry))) / 2  # axis distance in [0, pi/2]
    return _fold(ry if d <= np.pi / 4 else ry + np.pi / 2)


def creep_heading(world: dict[int, np.ndarray], min_displacement: float, min_consistency: float) -> float | None:
    """World heading (KITTI ry in the reference camera) of a slow but consistent displacement, or None.

    ``world[t]`` (3,): the object's position in the reference camera at window index t (metres).
    A least-squares line through the ground-plane positions against time gives a velocity v; the
    object creeps when (1) the displacement the line spans, |v| (t_last - t_first), is at least
    ``min_displacement`` (m) and (2) it is consistent: the correlation of the positions along v
    with time is at least ``min_consistency`` (1 for steady motion; noise around a standing
    object, and a back-and-forth drift, score low, so that a jittered registration does not
    read as a direction). Fewer than 3 frames: None.
    """
    fr = np.array(sorted(world), float)
    if len(fr) < 3:
        return None
    xz = np.array([np.asarray(world[int(t)], float)[[0, 2]] for t in fr])
    if not np.isfinite(xz).all():
        return None
    tc = fr - fr.mean()
    vel = (tc[:, None] * (xz - xz.mean(0))).sum(0) / (tc ** 2).sum()
    speed = float(np.linalg.norm(vel))
    if speed * (fr[-1] - fr[0]) < min_displacement or speed <= 0:
        return None
    along = (xz - xz.mean(0)) @ (vel / speed)
    if along.std() <= 0 or float(np.corrcoef(tc, along)[0, 1]) < min_consistency:
        return None
    return G.direction_to_ry(vel[0], vel[1])


def _fold(ry: float) -> float:
    out = float(np.mod(ry + np.pi / 2, np.pi) - np.pi / 2)
    return -np.pi / 2 if out >= np.pi / 2 else out
