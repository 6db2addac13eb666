"""Trajectory-guided shape fusion (PLOT Sec. 3.4, Eq. 8).

For one object track:
    1. reference frame r: of ``fusion.ref_candidates`` frames spread over the track's observed
       frames, the one whose registrations (Eq. 6) of all the track's frames have the least total
       error (mean inlier RMSE, each failed registration costing the RANSAC threshold twice);
    2. per observed frame t, the matched predicted mask (eroded) is lifted with depth, gated
       around the mask's median depth, and mapped to r by the registration t -> r; their union is
       the fused cloud (Eq. 8);
    3. outliers removed with Open3D: statistical (``remove_statistical_outlier``), radius
       (``remove_radius_outlier``) or DBSCAN (``cluster_dbscan``, largest cluster kept);
    4. the cloud is re-projected into every frame t with a registration by the inverse transform.
Without fusion (``fusion.enabled`` False) each frame keeps its own lifted mask points.

Convention: points in metres; ``to_ref[t]`` (4,4) maps camera t's object points to camera r.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from plot_train.plot import _geom as G
from plot_train.plot.config import FusionConfig, OutlierConfig
from plot_train.plot.flags import BoxFlag
from plot_train.plot.motion import ObjectPoints, register_object_pairs

REF_PROBE_FRAMES = 8  # frames on which the reference candidates are compared


@dataclass
class _Fixed:
    """A registration given as a 4x4 (the ego-motion transform), with the same read-only interface."""

    M: np.ndarray
    rmse: float
    ok: bool = True

    def matrix(self) -> np.ndarray:
        return self.M


@dataclass
class FusedObject:
    """The fused pseudo-LiDAR of one track.

    ``points_ref`` (n,3) in camera ``ref``; ``to_ref[t]`` (4,4) for every frame t with a valid
    registration; ``frame_points[t]`` the lifted mask points of observed frame t (own camera);
    ``rmse[t]`` registration RMSE (m).
    """

    ref: int
    points_ref: np.ndarray
    to_ref: dict[int, np.ndarray]
    frame_points: dict[int, np.ndarray]
    rmse: dict[int, float] = field(default_factory=dict)
    flags: list[str] = field(default_factory=list)

    def points_in(self, t: int) -> np.ndarray:
        """The fused cloud in camera t (inverse of t -> ref); empty if t has no registration."""
        if t not in self.to_ref or len(self.points_ref) == 0:
            return np.zeros((0, 3))
        return G.transform(G.invert(self.to_ref[t]), self.points_ref)


def lift_mask(mask: np.ndarray, depth: np.ndarray, K: np.ndarray, *, erode: int, max_points: int,
              depth_gate: float, rng: np.random.Generator) -> np.ndarray:
    """Mask pixels lifted with depth (camera frame, m), subsampled to ``max_points``, depth-gated."""
    import cv2

    rows = np.flatnonzero(mask.any(1))
    if len(rows) == 0:
        return np.zeros((0, 3))
    cols = np.flatnonzero(mask.any(0))
    # work in the mask's box (padded for the erosion): a full-frame erode per mask costs more than the rest
    pad = max(erode, 0) + 1  # empty pixels around the box: the erosion sees the mask's true edge there
    r0, r1 = max(rows[0] - pad, 0), min(rows[-1] + 1 + pad, mask.shape[0])
    c0, c1 = max(cols[0] - pad, 0), min(cols[-1] + 1 + pad, mask.shape[1])
    mc, dc = mask[r0:r1, c0:c1], depth[r0:r1, c0:c1]
    m = mc
    if erode > 0:
        e = cv2.erode(mc.astype(np.uint8), np.ones((2 * erode + 1,) * 2, np.uint8)).astype(bool)
        if e.sum() >= 10:
            m = e
    v, u = np.nonzero(m & (dc > 0) & np.isfinite(dc))
    if len(u) == 0:
        return np.zeros((0, 3))
    v, u = v + r0, u + c0
    if len(u) > max_points:
        pick = rng.choice(len(u), max_points, replace=False)
        v, u = v[pick], u[pick]
    z = depth[v, u].astype(float)
    med = np.median(z)
    keep = np.abs(z - med) <= depth_gate + 0.1 * med
    return G.backproject(np.stack([u[keep], v[keep]], 1).astype(float), z[keep], K)


def remove_outliers(points: np.ndarray, outliers: OutlierConfig) -> np.ndarray:
    """Open3D outlier removal of (n,3) points (m) by ``outliers.method``; returns the kept points.

    Too few points for the filter (no more than its largest neighbour count) -> unchanged.
    """
    method = outliers.method
    if method == "none" or len(points) < max(outliers.statistical_neighbors, outliers.radius_min_points,
                                             outliers.dbscan_min_points) + 1:
        return points
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, float)))
    if method == "statistical":
        _, idx = pc.remove_statistical_outlier(nb_neighbors=outliers.statistical_neighbors,
                                               std_ratio=outliers.statistical_std_ratio)
        keep = np.asarray(idx, int)
    elif method == "radius":
        _, idx = pc.remove_radius_outlier(nb_points=outliers.radius_min_points, radius=outliers.radius_radius)
        keep = np.asarray(idx, int)
    elif method == "dbscan":
        labels = np.asarray(pc.cluster_dbscan(eps=outliers.dbscan_eps, min_points=outliers.dbscan_min_points,
                                              print_progress=False))
        if (labels >= 0).sum() == 0:
            return points
        best = np.bincount(labels[labels >= 0]).argmax()
        keep = np.flatnonzero(labels == best)
    else:
        raise ValueError(f"outliers.method '{method}' unknown")
    return points[keep] if len(keep) >= 3 else points


def ego_consistent(op: ObjectPoints, t: int, r: int, cam_to_ref: np.ndarray, threshold: float, min_common: int,
                   rel: float):
    """The ego-motion transform camera t -> camera r if the object's tracked points agree with it.

    A static object moves with the ego-motion alone; where its correspondences (t, r) fit
    inv(cam_to_ref[r]) @ cam_to_ref[t] with a median residual under ``threshold`` m, that transform
    (estimated from hundreds of background tracks) is better conditioned than the object's own
    registration from a small, possibly truncated patch. The gate is max(``threshold``, ``rel`` x
    median depth) metres. Returns (4x4, median residual) or None.
    """
    common = op.valid[t] & op.valid[r]
    if common.sum() < max(3, min_common):
        return None
    T = G.invert(cam_to_ref[r]) @ cam_to_ref[t]
    res = np.linalg.norm(G.transform(T, op.points[t][common]) - op.points[r][common], axis=1)
    med = float(np.median(res))
    # depth noise grows with depth: allow ``rel`` x the points' median depth (never less than threshold)
    z = float(np.median(op.points[r][common][:, 2]))
    return (T, med) if med <= max(threshold, rel * z) else None


def fuse_object(op: ObjectPoints, observations: dict[int, int], frames_span: list[int],
                frame_points: dict[int, np.ndarray], fusion: FusionConfig, outliers: OutlierConfig, *,
                with_scale: bool, seed: int, cam_to_ref: np.ndarray | None = None) -> FusedObject:
    """Steps 1-4 of the module docstring for one track.

    ``observations`` (window index -> mask index), ``frames_span`` the window indices from the
    first to the last observation, ``frame_points[t]`` (n,3) the lifted mask points of observed
    frame t (camera t, m). ``with_scale``: Sim(3) registrations. ``seed``: RANSAC's (per pair,
    derived from it). With ``cam_to_ref`` (T,4,4) and ``fusion.static_ego_registration``, a frame
    whose object points agree with the ego-motion (see ``ego_consistent``) uses the ego-motion
    transform instead of Eq. 6's.
    """
    obs_frames = sorted(observations)
    if not fusion.enabled:
        # no fusion: no registrations, each observed frame keeps its own cloud
        return FusedObject(obs_frames[0], np.zeros((0, 3)), {}, frame_points, {}, [BoxFlag.NO_FUSION])
    n_c = min(fusion.ref_candidates, len(obs_frames))
    cand = sorted({obs_frames[int(round(i))] for i in np.linspace(0, len(obs_frames) - 1, n_c)})
    # prefer frames with many lifted points (a near, unoccluded view) as candidates too
    richest = max(obs_frames, key=lambda t: len(frame_points.get(t, ())))
    if richest not in cand:
        cand.append(richest)
    # each (t, r) pair is registered once: the final pass over the whole span reuses the probes
    # of the chosen reference (same seed per pair: the result of recomputing it, up to rounding)
    pair_cache: dict[tuple[int, int], tuple[object | None, float]] = {}
    failed_cost = 2 * fusion.object_ransac_threshold

    def registrations(r: int, frames: list[int]):
        """Registrations t -> r of ``frames`` (failed ones left out) and their mean cost (m)."""
        todo = []
        for t in frames:
            if (t, r) in pair_cache:
                continue
            if cam_to_ref is not None and fusion.static_ego_registration and t != r:
                ego = ego_consistent(op, t, r, cam_to_ref, fusion.object_ransac_threshold, fusion.object_min_common,
                                     fusion.ego_relative_gate)
                if ego is not None:
                    pair_cache[(t, r)] = (_Fixed(ego[0], ego[1]), float(ego[1]))
                    continue
            todo.append(t)
        found = register_object_pairs(op, [(t, r) for t in todo], [seed + 31 * t + r for t in todo],
                                      with_scale=with_scale, threshold=fusion.object_ransac_threshold,
                                      iterations=fusion.object_ransac_iterations,
                                      min_common=fusion.object_min_common, yaw_only=fusion.object_yaw_only)
        for t, reg in zip(todo, found):
            pair_cache[(t, r)] = (reg, float(reg.rmse)) if reg.ok else (None, failed_cost)
        regs, cost = {}, 0.0
        for t in frames:
            reg, c = pair_cache[(t, r)]
            if reg is not None:
                regs[t] = reg
            cost += c
        return regs, cost / max(1, len(frames))

    # the reference is chosen on at most REF_PROBE_FRAMES frames spread over the span (cheap), then
    # registered to every frame
    probe = sorted({frames_span[int(round(i))] for i in np.linspace(0, len(frames_span) - 1,
                                                                      min(REF_PROBE_FRAMES, len(frames_span)))})
    best = None
    for r in cand:
        if len(frame_points.get(r, ())) == 0:
            continue
        regs, cost = registrations(r, probe)
        if best is None or cost < best[0] - 1e-9:
            best = (cost, r, regs)
    if best is not None:
        regs, _ = registrations(best[1], frames_span)
        best = (best[0], best[1], regs)
    if best is None:
        return FusedObject(obs_frames[0], np.zeros((0, 3)), {}, frame_points, {}, [BoxFlag.NO_POINTS])
    _, r, regs = best
    to_ref = {t: reg.matrix() for t, reg in regs.items()}
    parts = [G.transform(to_ref[t], frame_points[t]) for t in obs_frames if t in to_ref and len(frame_points.get(t, ()))]
    pts = np.concatenate(parts, 0) if parts else np.zeros((0, 3))
    pts = remove_outliers(pts, outliers)
    flags = [] if len(regs) == len(frames_span) else [BoxFlag.PARTIAL_REGISTRATION]
    return FusedObject(r, pts, to_ref, frame_points, {t: float(reg.rmse) for t, reg in regs.items()}, flags)
