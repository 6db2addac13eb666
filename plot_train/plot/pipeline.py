"""The PLOT labeler: one window of video in, temporally consistent KITTI boxes out.

``label_window(window, perception, config)`` runs perception (segmenter, depth, tracker) and then
the geometry stages, each a function of plain data:

    grounding (Sec. 3.1) -> camera motion (Eq. 4) -> Global Object Memory (Sec. 3.3)
      -> per object: registration (Eq. 6), shape fusion (Eq. 8), motion state and yaw (Eq. 5-7)
      -> box fitting -> WindowLabels

``label_from_perception`` runs the geometry stages alone on precomputed perception (benchmarks,
caches). ``single_frame_baseline`` is the one-frame, no-memory, no-fusion reference (a PCA box on
one frame's pseudo-LiDAR, as OVM3D-Det without its LLM priors) through the same functions.

Bad input never raises: an empty window, a window without detections, all-invalid depth, a static
camera, a one-frame window or an object with three points each give a defined result (no boxes or
a flagged box) and a line in ``WindowLabels.log``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from plot_train.data.frames import Frame, Window
from plot_train.data.kitti.objects import KittiObject
from plot_train.perception.protocols import Instances, Perception, Tracks
from plot_train.plot import _geom as G
from plot_train.plot.boxes import fit_track_boxes, to_kitti
from plot_train.plot.camera_motion import estimate_camera_motion
from plot_train.plot.config import PlotConfig
from plot_train.plot.fusion import fuse_object, lift_mask, remove_outliers
from plot_train.plot.grounding import Grounding, ground_window
from plot_train.plot.memory import detection_centres, run_memory
from plot_train.plot.motion import (
    car_rear_score,
    ego_heading,
    lshape_yaw,
    object_points,
    resolve_flip,
    robust_endpoint_displacement,
    trajectory_yaw_world,
    yaw_camera_to_world,
    yaw_world_to_camera,
)

SPARSE_DEPTH_FRACTION = 0.3  # depth valid on fewer pixels than this is sparse (projected LiDAR)


@dataclass
class WindowPerception:
    """Perception outputs of a window: per-frame instances and depth (T,H,W), and the tracks."""

    instances: list[Instances]
    depths: np.ndarray
    grounding: Grounding


@dataclass
class TrackSummary:
    """One labeled object of the window."""

    track_id: int
    cls: str
    score: float
    moving: bool
    displacement: float  # m, world (reference camera) frame, on the ground plane
    ref: int  # index (into the window) of the fusion reference frame
    n_points: int  # points of the fused cloud
    observed: list[int]  # window indices with a matched detection
    flags: list[str] = field(default_factory=list)


@dataclass
class WindowLabels:
    """Labels of one window. Length rule: the per-frame lists all have len(frame_ids) entries and,
    per frame, ``objects[t]``, ``track_ids[t]``, ``motion[t]``, ``flags[t]`` have equal lengths.

    ``cam_to_ref`` (T,4,4): camera of frame t -> camera of the window's first frame (metres).
    ``clouds`` (with ``return_clouds``): track id -> (reference window index, (n,3) points in that camera).
    ``point_tracks`` (with ``return_tracks``): the tracker's output over the window (all queries).
    """

    sequence: str
    frame_ids: list[int]
    objects: list[list[KittiObject]]
    track_ids: list[list[int]]
    motion: list[list[str]]
    flags: list[list[list[str]]]
    cam_to_ref: np.ndarray
    tracks: list[TrackSummary] = field(default_factory=list)
    clouds: dict[int, tuple[int, np.ndarray]] | None = None
    log: list[str] = field(default_factory=list)
    stats: dict[str, float] = field(default_factory=dict)
    point_tracks: Tracks | None = None

    @staticmethod
    def empty(sequence: str, frame_ids: list[int], reason: str) -> WindowLabels:
        T = len(frame_ids)
        return WindowLabels(sequence, list(frame_ids), [[] for _ in range(T)], [[] for _ in range(T)],
                            [[] for _ in range(T)], [[] for _ in range(T)], np.tile(np.eye(4), (T, 1, 1)),
                            log=[reason])

    def scores(self, t: int) -> list[float]:
        return [float(o.score) for o in self.objects[t]]


# ---------------------------------------------------------------------------------- perception
def run_perception(window: Window, perception: Perception, config: PlotConfig) -> WindowPerception:
    """Segmenter and depth on every frame, then the tracker on all queries (Sec. 3.1)."""
    frames = window.frames
    h, w = frames[0].height, frames[0].width
    instances = []
    for f in frames:
        inst = perception.segmenter.segment(f, list(config.prompts)) if perception.segmenter else Instances.empty(h, w)
        if inst.masks.shape[1:] != (h, w):
            raise ValueError(f"segmenter '{perception.segmenter.name}' returned masks {inst.masks.shape} for a "
                             f"{h}x{w} frame {f.key}")
        instances.append(inst)
    depths = np.zeros((len(frames), h, w), np.float32)
    for t, f in enumerate(frames):
        d = np.asarray(perception.depth.estimate(f).depth, np.float32)
        if d.shape != (h, w):
            raise ValueError(f"depth '{perception.depth.name}' returned {d.shape} for a {h}x{w} frame {f.key}")
        depths[t] = np.where(np.isfinite(d) & (d > 0), d, 0.0)
    g = ground_window(frames, instances, perception.tracker, object_points=config.object_points,
                      object_mask_erode=config.object_mask_erode, background_points=config.background_points,
                      background_query_every=config.background_query_every,
                      background_margin=config.background_margin, seed=config.seed,
                      background_exclude_boxes=config.background_exclude_boxes)
    return WindowPerception(instances, depths, g)


def depths_for_tracks(depths: np.ndarray) -> np.ndarray:
    """The depth maps tracks are lifted with: sparse depth (LiDAR, under SPARSE_DEPTH_FRACTION of the
    pixels valid) gets each empty pixel the nearest return within 4 px, since a tracked pixel
    rarely lands exactly on a return; dense depth is returned as it is (the same object)."""
    if (depths > 0).mean() < SPARSE_DEPTH_FRACTION:
        return np.stack([G.fill_sparse_depth(d) for d in depths])
    return depths


def label_window(window: Window, perception: Perception, config: PlotConfig | None = None, *,
                 return_clouds: bool = False, return_tracks: bool = False) -> WindowLabels:
    """Label one window (see module docstring). Never raises on bad input (the reason is logged)."""
    config = config or PlotConfig()
    if len(window.frames) == 0:
        return WindowLabels.empty(window.sequence, [], "empty window: nothing to label")
    t0 = time.perf_counter()
    wp = run_perception(window, perception, config)
    t_perc = time.perf_counter() - t0
    labels = label_from_perception(window, wp, config, return_clouds=return_clouds)
    labels.stats["seconds_perception"] = t_perc
    if return_tracks:
        labels.point_tracks = wp.grounding.tracks
    return labels


def label_from_perception(window: Window, wp: WindowPerception, config: PlotConfig, *,
                          return_clouds: bool = False) -> WindowLabels:
    """The geometry stages on precomputed perception."""
    frames = window.frames
    T = len(frames)
    ids = [f.key[1] for f in frames]
    if T == 0:
        return WindowLabels.empty(window.sequence, [], "empty window: nothing to label")
    timings: dict[str, float] = {}
    tick = time.perf_counter()
    K = np.asarray(frames[0].K, float)
    h, w = frames[0].height, frames[0].width
    out = WindowLabels.empty(window.sequence, ids, f"window {window.sequence}:{ids[0]}-{ids[-1]} ({T} frames)")
    log = out.log
    n_det = sum(len(i) for i in wp.instances)
    if n_det == 0:
        log.append("no detections in the window: no boxes")
    if not (wp.depths > 0).any():
        log.append("depth is invalid everywhere: no 3D points, no boxes")
        return out
    if T == 1:
        log.append("one-frame window: no camera motion, no temporal association (single-frame boxes)")

    # ---- sparse depth (LiDAR): tracks sample the nearest return within a few pixels
    track_depths = depths_for_tracks(wp.depths)
    if track_depths is not wp.depths:
        log.append("sparse depth: track points take the nearest depth within 4 px")

    # ---- camera motion (Eq. 4)
    g = wp.grounding
    bg = g.background
    cm = estimate_camera_motion(g.tracks.tracks[:, bg], g.tracks.visibility[:, bg], track_depths, K,
                                visibility_threshold=config.visibility_threshold,
                                max_depth=config.background_max_depth, with_scale=config.with_scale,
                                threshold=config.camera_ransac_threshold,
                                iterations=config.camera_ransac_iterations, min_common=config.camera_min_common,
                                seed=config.seed)
    log.extend(cm.log)
    out.cam_to_ref = cm.cam_to_ref
    if T > 1 and np.linalg.norm(cm.cam_to_ref[-1][:3, 3]) < 0.05 and cm.ok.all():
        log.append("static camera: ego-motion is the identity (object motion still estimated)")
    timings["camera_motion"] = time.perf_counter() - tick
    if n_det == 0:
        out.stats.update({f"seconds_{k}": v for k, v in timings.items()})
        return out

    # ---- Global Object Memory (Sec. 3.3)
    tick = time.perf_counter()
    centres = detection_centres(wp.instances, wp.depths, K, cm.cam_to_ref)
    mem = run_memory(wp.instances, g, centres, hungarian_iou=config.hungarian_iou, tau=config.tau,
                     max_missed=config.max_missed, min_track_length=config.min_track_length,
                     min_tracked_points=config.min_tracked_points, gom_class_vote=config.gom_class_vote,
                     gom_merge_duplicates=config.gom_merge_duplicates, gom_relink=config.gom_relink,
                     gom_discard_incoherent=config.gom_discard_incoherent, merge_iou=config.merge_iou,
                     merge_min_fraction=config.merge_min_fraction, relink_distance=config.relink_distance,
                     incoherent_depth_jump=config.incoherent_depth_jump)
    log.extend(mem.log)
    out.stats.update({f"gom_{k}": float(v) for k, v in mem.stats.items()})
    timings["memory"] = time.perf_counter() - tick
    if not mem.tracks:
        log.append("memory kept no object track (all too short, low-score or incoherent)")

    # ---- per object: registration + fusion (Eq. 6, 8)
    tick = time.perf_counter()
    rng = np.random.default_rng(config.seed)
    per_track = []
    for tr in mem.tracks:
        span = list(range(min(tr.observations), max(tr.observations) + 1))
        masks_at = {t: wp.instances[t].masks[k] for t, k in tr.observations.items()}
        qidx = np.concatenate([g.object_queries.get((t, k), np.zeros(0, np.int64))
                               for t, k in tr.observations.items()]).astype(np.int64)
        op = object_points(qidx, g.tracks.tracks, g.tracks.visibility, track_depths, K, masks_at)
        fpts = {t: lift_mask(m, wp.depths[t], K, erode=config.fusion_mask_erode,
                             max_points=config.fusion_points_per_frame, depth_gate=config.depth_gate, rng=rng)
                for t, m in masks_at.items()}
        fused = fuse_object(op, tr.observations, span, fpts, config, seed=config.seed + 1000 * tr.track_id,
                            cam_to_ref=cm.cam_to_ref)
        if config.fusion:
            clouds = {t: fused.points_in(t) for t in span if t in fused.to_ref}
        else:
            clouds = {t: remove_outliers(p, config.outlier_filter, statistical_neighbors=config.statistical_neighbors,
                                         statistical_std_ratio=config.statistical_std_ratio,
                                         radius_radius=config.radius_radius, radius_min_points=config.radius_min_points,
                                         dbscan_eps=config.dbscan_eps, dbscan_min_points=config.dbscan_min_points)
                      for t, p in fpts.items()}
        clouds = {t: c for t, c in clouds.items() if len(c)}
        if not clouds:
            log.append(f"track {tr.track_id} ({tr.cls}): no 3D points (depth invalid on its masks): no boxes")
            continue
        ref_cloud = fused.points_ref if (config.fusion and len(fused.points_ref)) else \
            clouds[max(clouds, key=lambda t: len(clouds[t]))]
        ref = fused.ref if (config.fusion and len(fused.points_ref)) else max(clouds, key=lambda t: len(clouds[t]))
        if config.gom_discard_incoherent and len(ref_cloud) >= config.min_box_points:
            ext = np.percentile(ref_cloud, 98, 0) - np.percentile(ref_cloud, 2, 0)
            if ext.max() > config.incoherent_max_size:
                log.append(f"track {tr.track_id} ({tr.cls}): fused cloud {ext.max():.1f} m across > "
                           f"{config.incoherent_max_size} m: incoherent, discarded")
                out.stats["gom_incoherent_size"] = out.stats.get("gom_incoherent_size", 0) + 1
                continue
        world = {t: G.transform(cm.cam_to_ref[t], np.median(c, 0)[None])[0] for t, c in clouds.items()}
        disp = robust_endpoint_displacement(world)
        per_track.append((tr, fused, clouds, ref, ref_cloud, world, disp))
    timings["fusion"] = time.perf_counter() - tick

    # ---- motion state and yaw (Eq. 5-7); moving objects first (their headings resolve static flips)
    tick = time.perf_counter()
    moving_heads: dict[str, list[float]] = {}
    yaws_all = {}
    for tr, _fused, clouds, _ref, _ref_cloud, world, disp in per_track:
        if disp > config.moving_displacement and len(world) >= 2:
            yw = trajectory_yaw_world(world, config.yaw_smoothing_frames)
            yaws_all[tr.track_id] = {t: yaw_world_to_camera(yw[t], cm.cam_to_ref[t]) for t in clouds if t in yw}
            moving_heads.setdefault(tr.cls, []).append(float(np.median(list(yw.values()))))
    ego = ego_heading(cm.cam_to_ref)
    for tr, _fused, clouds, ref, ref_cloud, _world, _disp in per_track:
        if tr.track_id in yaws_all:
            continue
        ry_ref = static_yaw(ref_cloud, config.static_yaw)
        rear = car_rear_score(ref_cloud, ry_ref) if config.static_shape_cue and tr.cls == "Car" else 0.0
        if rear > config.shape_cue_margin:
            ry_ref = G.wrap_angle(ry_ref + np.pi)
        ry_w = yaw_camera_to_world(ry_ref, cm.cam_to_ref[ref])
        if abs(rear) > config.shape_cue_margin:
            out.stats["static_heading_by_shape"] = out.stats.get("static_heading_by_shape", 0) + 1
        elif config.resolve_static_flip:
            refdir = ego
            near = [m for m in moving_heads.get(tr.cls, [])
                    if abs(G.wrap_angle(2 * (m - ry_w))) < 2 * np.radians(30)]  # same axis, either heading
            if near:
                refdir = near[0]
            ry_w = resolve_flip(ry_w, refdir)
        yaws_all[tr.track_id] = {t: yaw_world_to_camera(ry_w, cm.cam_to_ref[t]) for t in clouds}
    timings["motion"] = time.perf_counter() - tick

    # ---- boxes
    tick = time.perf_counter()
    clouds_out = {} if return_clouds else None
    for tr, fused, clouds, ref, ref_cloud, world, disp in per_track:
        moving = disp > config.moving_displacement and len(world) >= 2
        boxes = fit_track_boxes(clouds, yaws_all[tr.track_id], tr.cls, config, pad_px=config.fusion_mask_erode,
                                fy=float(K[1, 1]))
        n_objs = 0
        for t, b in sorted(boxes.items()):
            observed = t in tr.observations
            # observed: geometric mean of the track's and this frame's detection score (ranks frames
            # within a track, which the AP's score sweep needs); recovered: the track score, discounted
            score = float(np.sqrt(tr.score * float(wp.instances[t].scores[tr.observations[t]]))) if observed \
                else tr.score * config.recovered_score_factor
            obj = to_kitti(b, tr.cls, score, K, w, h)
            if obj is None:
                continue
            fl = list(b.flags) + list(fused.flags) + ([] if observed else ["recovered"]) + \
                (["few_points"] if len(clouds[t]) < config.min_box_points else [])
            src = wp.instances[t].source
            if observed and src is not None:
                # how this frame's mask was made (e.g. the boxes segmenter: depth_mode / eroded_box)
                fl.append(f"mask:{src[tr.observations[t]]}")
            out.objects[t].append(obj)
            out.track_ids[t].append(tr.track_id)
            out.motion[t].append("moving" if moving else "static")
            out.flags[t].append(sorted(set(fl)))
            n_objs += 1
        if n_objs == 0:
            log.append(f"track {tr.track_id} ({tr.cls}): no box in view in any frame")
            continue
        out.tracks.append(TrackSummary(tr.track_id, tr.cls, tr.score, bool(moving), float(disp), int(ref),
                                       int(len(ref_cloud)), sorted(tr.observations),
                                       sorted(set(fused.flags))))
        if clouds_out is not None:
            clouds_out[tr.track_id] = (int(ref), np.asarray(ref_cloud))
    out.clouds = clouds_out
    timings["boxes"] = time.perf_counter() - tick
    out.stats.update({f"seconds_{k}": v for k, v in timings.items()})
    out.stats["seconds_geometry"] = float(sum(timings.values()))
    return out


def static_yaw(points: np.ndarray, method: str) -> float:
    """Yaw axis (folded, the heading is resolved later) of a static object's cloud: PCA, L-shape or auto."""
    if len(points) < 3:
        return 0.0
    if method == "pca":
        return G.pca_yaw(points)
    ry, on_sides = lshape_yaw(points, return_fit=True)
    if method == "lshape" or on_sides >= AUTO_LSHAPE_MIN_ON_SIDES:
        return ry
    return G.pca_yaw(points)  # "auto": a smeared cloud has no clean sides; PCA's axis is steadier there


# "auto" static yaw: L-shape fit when at least this share of the points lies on the rectangle's
# sides (a crisp cloud, e.g. clean depth), else PCA (measured on the sim presets, docs/bench/plot.md)
AUTO_LSHAPE_MIN_ON_SIDES = 0.5


# ---------------------------------------------------------------------------------- baseline
def single_frame_baseline(frame: Frame, perception: Perception, config: PlotConfig | None = None) -> WindowLabels:
    """One frame, no memory, no fusion: a PCA box per detection on that frame's pseudo-LiDAR.

    Uses the same lifting, outlier filter, PCA yaw (flip toward the camera's +z axis) and box fit
    as ``label_window``. Every detection of the segmenter is kept (there is no memory to apply tau).
    """
    config = config or PlotConfig()
    out = WindowLabels.empty(frame.key[0], [frame.key[1]], f"single-frame baseline {frame.key}")
    h, w = frame.height, frame.width
    inst = perception.segmenter.segment(frame, list(config.prompts)) if perception.segmenter else Instances.empty(h, w)
    depth = np.asarray(perception.depth.estimate(frame).depth, np.float32)
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0)
    K = np.asarray(frame.K, float)
    if len(inst) == 0:
        out.log.append("no detections: no boxes")
        return out
    if not (depth > 0).any():
        out.log.append("depth is invalid everywhere: no boxes")
        return out
    rng = np.random.default_rng(config.seed)
    eye = np.eye(4)[None]
    ego = ego_heading(eye)
    for k in range(len(inst)):
        pts = lift_mask(inst.masks[k], depth, K, erode=config.fusion_mask_erode,
                        max_points=config.fusion_points_per_frame, depth_gate=config.depth_gate, rng=rng)
        pts = remove_outliers(pts, config.outlier_filter, statistical_neighbors=config.statistical_neighbors,
                              statistical_std_ratio=config.statistical_std_ratio, radius_radius=config.radius_radius,
                              radius_min_points=config.radius_min_points, dbscan_eps=config.dbscan_eps,
                              dbscan_min_points=config.dbscan_min_points)
        if len(pts) == 0:
            out.log.append(f"detection {k}: no valid depth on its mask")
            continue
        ry = static_yaw(pts, config.static_yaw)
        if config.resolve_static_flip:
            ry = resolve_flip(ry, ego)
        cls = inst.classes[k]
        boxes = fit_track_boxes({0: pts}, {0: ry}, cls, config, pad_px=config.fusion_mask_erode, fy=float(K[1, 1]))
        if 0 not in boxes:
            continue
        obj = to_kitti(boxes[0], cls, float(inst.scores[k]), K, w, h)
        if obj is None:
            continue
        out.objects[0].append(obj)
        out.track_ids[0].append(k)
        out.motion[0].append("static")
        out.flags[0].append(sorted(set(boxes[0].flags + ["single_frame"])))
    return out
