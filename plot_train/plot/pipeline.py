"""The PLOT labeler: one window of video in, temporally consistent KITTI boxes out.

``label_window(window, perception, config)`` runs perception (segmenter, depth, tracker) and then
the geometry stages, each a function of plain data taking its own section of the config:

    grounding (Sec. 3.1) -> camera motion (Eq. 4) -> Global Object Memory (Sec. 3.3)
      -> per object: registration (Eq. 6) and shape fusion (Eq. 8)   -> TrackRecord
      -> motion state and yaw (Eq. 5-7)                              -> TrackRecord.moving, .yaws
      -> box fitting -> WindowLabels

``label_from_perception`` runs the geometry stages alone on precomputed perception (benchmarks,
caches). ``single_frame_baseline`` is the one-frame, no-memory, no-fusion reference (a PCA box on
one frame's pseudo-LiDAR, as OVM3D-Det without its LLM priors) through the same functions.
``window_link`` registers the last frame of a window to the first of the next (for chaining the
poses of consecutive windows).

Bad input never raises: an empty window, a window without detections, all-invalid depth, a static
camera, a one-frame window or an object with three points each give a defined result (no boxes or
a flagged box) and a line in ``WindowLabels.log``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from plot_train.data.frames import Frame, Window
from plot_train.data.kitti.objects import KittiObject
from plot_train.perception.protocols import Instances, Perception, Tracks
from plot_train.plot import _geom as G
from plot_train.plot.boxes import fit_track_boxes, to_kitti
from plot_train.plot.camera_motion import CameraMotion, estimate_camera_motion
from plot_train.plot.config import CameraConfig, FusionConfig, MotionConfig, PlotConfig
from plot_train.plot.flags import BoxFlag, MotionState
from plot_train.plot.fusion import FusedObject, fuse_object, lift_mask, remove_outliers
from plot_train.plot.ground import GroundPlane, frame_ground_planes
from plot_train.plot.grounding import Grounding, ground_window
from plot_train.plot.memory import ObjectTrack, detection_centres, run_memory
from plot_train.plot.motion import (
    ObjectPoints,
    car_rear_score,
    creep_heading,
    ego_heading,
    face_axis,
    lshape_fit,
    nearer_axis,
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
    motion: list[list[MotionState]]
    flags: list[list[list[str]]]  # BoxFlag members and ``mask:<source>`` strings
    cam_to_ref: np.ndarray
    tracks: list[TrackSummary] = field(default_factory=list)
    clouds: dict[int, tuple[int, np.ndarray]] | None = None
    log: list[str] = field(default_factory=list)
    stats: dict[str, float] = field(default_factory=dict)
    point_tracks: Tracks | None = None
    perception: WindowPerception | None = None

    @staticmethod
    def empty(sequence: str, frame_ids: list[int], reason: str) -> WindowLabels:
        T = len(frame_ids)
        return WindowLabels(sequence, list(frame_ids), [[] for _ in range(T)], [[] for _ in range(T)],
                            [[] for _ in range(T)], [[] for _ in range(T)], np.tile(np.eye(4), (T, 1, 1)),
                            log=[reason])

    def scores(self, t: int) -> list[float]:
        return [float(o.score) for o in self.objects[t]]

    def add_box(self, t: int, obj: KittiObject, track_id: int, motion: MotionState, flags: list[str]) -> None:
        """Append one box to frame t (keeps the length rule)."""
        self.objects[t].append(obj)
        self.track_ids[t].append(track_id)
        self.motion[t].append(motion)
        self.flags[t].append(flags)


@dataclass
class TrackRecord:
    """One memory track carried from fusion through the yaw stage to its boxes.

    Frames are window indices. ``clouds[t]`` (n,3): the track's points in camera t (the fused cloud
    re-projected, or frame t's own lifted points without fusion), non-empty ones only;
    ``ref_cloud`` (n,3) the track's cloud in camera ``ref``; ``world[t]`` (3,) the median of
    ``clouds[t]`` in the reference camera (frame 0); ``displacement`` (m, ground plane) between the
    first and last world positions. ``moving`` and ``yaws[t]`` (KITTI ry in camera t, radians) are
    set by the yaw stage (``assign_yaws``).
    """

    track: ObjectTrack
    fused: FusedObject
    clouds: dict[int, np.ndarray]
    ref: int
    ref_cloud: np.ndarray
    world: dict[int, np.ndarray]
    displacement: float
    moving: bool = False
    yaws: dict[int, float] = field(default_factory=dict)


class _StageClock:
    """Seconds per named stage, in the order the stages ran (``WindowLabels.stats['seconds_<stage>']``)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[stage] = time.perf_counter() - t0

    def stats(self) -> dict[str, float]:
        return {f"seconds_{k}": v for k, v in self.seconds.items()}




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
    g = ground_window(frames, instances, perception.tracker, config.grounding, seed=config.seed)
    return WindowPerception(instances, depths, g)


def is_sparse_depth(depths: np.ndarray) -> bool:
    """Depth valid on fewer than SPARSE_DEPTH_FRACTION of the pixels: projected LiDAR, not a depth model."""
    return bool((depths > 0).mean() < SPARSE_DEPTH_FRACTION)


def depths_for_tracks(depths: np.ndarray, camera: CameraConfig | None = None,
                      tracks: Tracks | None = None) -> np.ndarray:
    """The depth maps tracks are lifted with: sparse depth (LiDAR, under SPARSE_DEPTH_FRACTION of the
    pixels valid) is filled, since a tracked pixel rarely lands exactly on a return, as
    ``camera.sparse_depth`` says: "nearest" (each empty pixel the nearest return within 4 px) or
    "triangles" (``_geom.interpolate_sparse_depth``; with ``tracks`` (the window's, (T, N, 2) pixels)
    only the pixels around the tracked positions, the ones ``_geom.sample_depth`` reads, are
    interpolated, the rest keep the nearest return); dense depth is returned as it is (the same object)."""
    camera = camera or CameraConfig()
    if not is_sparse_depth(depths):
        return depths
    if camera.sparse_depth == "nearest":
        return np.stack([G.fill_sparse_depth(d) for d in depths])
    out = []
    for t, d in enumerate(depths):
        where = None if tracks is None else _around(tracks.tracks[t], d.shape)
        out.append(G.interpolate_sparse_depth(d, camera.triangle_max_edge, camera.triangle_depth_ratio, where=where))
    return np.stack(out)


def _around(xy: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool: the 2 x 2 pixels around each sub-pixel position (x, y) of ``xy`` (N, 2)."""
    h, w = shape
    mask = np.zeros(shape, bool)
    xy = xy[np.isfinite(xy).all(1)]
    x0, y0 = np.floor(xy[:, 0]).astype(np.int64), np.floor(xy[:, 1]).astype(np.int64)
    for dx in (0, 1):
        for dy in (0, 1):
            x, y = x0 + dx, y0 + dy
            ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
            mask[y[ok], x[ok]] = True
    return mask


# ---------------------------------------------------------------------------------- the window
def label_window(window: Window, perception: Perception, config: PlotConfig | None = None, *,
                 return_clouds: bool = False, return_tracks: bool = False,
                 return_perception: bool = False) -> WindowLabels:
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
    if return_perception:  # masks, depth and tracks for a recording (plot_train.plot.rerun_recording)
        labels.perception = wp
    return labels


def label_from_perception(window: Window, wp: WindowPerception, config: PlotConfig, *,
                          return_clouds: bool = False) -> WindowLabels:
    """The geometry stages on precomputed perception (module docstring), timed stage by stage."""
    ids = [f.key[1] for f in window.frames]
    if not ids:
        return WindowLabels.empty(window.sequence, [], "empty window: nothing to label")
    out = WindowLabels.empty(window.sequence, ids, f"window {window.sequence}:{ids[0]}-{ids[-1]} ({len(ids)} frames)")
    if not _usable(wp, len(ids), out.log):
        return out
    K = np.asarray(window.frames[0].K, float)
    clock = _StageClock()
    with clock("camera_motion"):
        track_depths = depths_for_tracks(wp.depths, config.camera, wp.grounding.tracks)
        if track_depths is not wp.depths:
            out.log.append("sparse depth: track points take the nearest depth within 4 px"
                           if config.camera.sparse_depth == "nearest" else
                           "sparse depth: track points take depth interpolated over the returns' triangles")
        cm = background_camera_motion(wp.grounding, track_depths, K, config.camera, with_scale=config.camera_sim3,
                                      seed=config.seed, instances=wp.instances, sparse=is_sparse_depth(wp.depths))
        out.log.extend(cm.log)
        out.cam_to_ref = cm.cam_to_ref
        if len(ids) > 1 and np.linalg.norm(cm.cam_to_ref[-1][:3, 3]) < 0.05 and cm.ok.all():
            out.log.append("static camera: ego-motion is the identity (object motion still estimated)")
    if sum(len(i) for i in wp.instances) == 0:
        out.stats.update(clock.stats())
        return out
    with clock("memory"):
        centres = detection_centres(wp.instances, wp.depths, K, cm.cam_to_ref)
        mem = run_memory(wp.instances, wp.grounding, centres, config.memory)
        out.log.extend(mem.log)
        out.stats.update({f"gom_{k}": float(v) for k, v in mem.stats.items()})
    if not mem.tracks:
        out.log.append("memory kept no object track (all too short, low-score or incoherent)")
    with clock("fusion"):
        records = fuse_tracks(mem.tracks, wp, track_depths, K, cm.cam_to_ref, config, out)
    with clock("motion"):
        assign_yaws(records, cm.cam_to_ref, config.motion, out.stats)
    with clock("boxes"):
        ground = frame_ground_planes(wp.depths, wp.instances, K, config.boxes, config.seed) \
            if config.boxes.ground_bottom else None
        add_track_boxes(out, records, wp.instances, K, (window.frames[0].width, window.frames[0].height), config,
                        return_clouds=return_clouds, cam_ok=cm.ok, depths=wp.depths, ground=ground)
    out.stats.update(clock.stats())
    out.stats["seconds_geometry"] = float(sum(clock.seconds.values()))
    return out


def _usable(wp: WindowPerception, n_frames: int, log: list[str]) -> bool:
    """Log what the window lacks (detections, valid depth, a second frame); False when nothing can be lifted."""
    if sum(len(i) for i in wp.instances) == 0:
        log.append("no detections in the window: no boxes")
    if not (wp.depths > 0).any():
        log.append("depth is invalid everywhere: no 3D points, no boxes")
        return False
    if n_frames == 1:
        log.append("one-frame window: no camera motion, no temporal association (single-frame boxes)")
    return True


def background_camera_motion(grounding: Grounding, track_depths: np.ndarray, K: np.ndarray, camera: CameraConfig,
                             *, with_scale: bool, seed: int, instances: Sequence[Instances] | None = None,
                             sparse: bool = False) -> CameraMotion:
    """Eq. 4 on a grounding's background tracks lifted with ``track_depths`` (T,H,W) metres, K (3,3).
    With ``camera.exclude_object_tracks`` and the window's ``instances``, tracks that enter an object's
    predicted or tracked mask in any frame are left out (:func:`plot_train.plot.background.object_tracks`);
    ``sparse``: the window's depth is sparse (LiDAR), for ``camera.depth_noise="auto"``."""
    bg = grounding.background
    log = []
    if camera.exclude_object_tracks and instances is not None and len(bg):
        from plot_train.plot.background import object_tracks

        moving = object_tracks(grounding, instances)
        log.append(f"camera motion: {int(moving.sum())} of {len(bg)} background tracks enter an object's "
                   f"mask in some frame; left out")
        bg = bg[~moving]
    cm = estimate_camera_motion(grounding.tracks.tracks[:, bg], grounding.tracks.visibility[:, bg], track_depths,
                                K, camera, with_scale=with_scale, seed=seed, sparse=sparse)
    cm.log[:0] = log
    return cm


def window_link(prev_last: Frame, first: Frame, perception: Perception, config: PlotConfig) -> np.ndarray | None:
    """cam(``first``) -> cam(``prev_last``) (4,4, metres): the first frame of a window registered to the
    last frame of the previous one, or None when the pair cannot be registered.

    One 2-frame camera registration (Eq. 4) on the pair's own perception. Two overrides, both
    because the pair is not a window: ``camera.visibility_threshold`` is 0.0 since the window rule
    (a background track must be visible in that fraction of the window's frames) says nothing on
    two frames: there it only repeats the mutual visibility that the registration of the pair
    demands anyway, and would log a dropped threshold where too few tracks reach it; and
    ``grounding.object_points`` is 1, since the pair's object tracks are never used (background
    queries avoid the masks either way).
    """
    wp = run_perception(Window(first.key[0], [prev_last, first]), perception, config.replace(object_points=1))
    pair_camera = dataclasses.replace(config.camera, visibility_threshold=0.0)
    cm = background_camera_motion(wp.grounding, depths_for_tracks(wp.depths, config.camera, wp.grounding.tracks),
                                  first.K, pair_camera,
                                  with_scale=config.camera_sim3, seed=config.seed, instances=wp.instances,
                                  sparse=is_sparse_depth(wp.depths))
    return cm.cam_to_ref[1] if cm.ok[1] else None


# ---------------------------------------------------------------------------------- per object
def fuse_tracks(tracks: Sequence[ObjectTrack], wp: WindowPerception, track_depths: np.ndarray, K: np.ndarray,
                cam_to_ref: np.ndarray, config: PlotConfig, out: WindowLabels) -> list[TrackRecord]:
    """Registration and fusion (Eq. 6, 8) of every track; tracks without points or with an incoherent
    cloud are left out (logged in ``out``). One random generator, seeded by ``config.seed``, draws
    the lifted mask points of all tracks in order."""
    rng = np.random.default_rng(config.seed)
    records = []
    for tr in tracks:
        fused, clouds = _track_clouds(tr, wp, track_depths, K, cam_to_ref, config, rng)
        if not clouds:
            out.log.append(f"track {tr.track_id} ({tr.cls}): no 3D points (depth invalid on its masks): no boxes")
            continue
        if config.fusion.enabled and len(fused.points_ref):
            ref, ref_cloud = fused.ref, fused.points_ref
        else:
            ref = max(clouds, key=lambda t: len(clouds[t]))
            ref_cloud = clouds[ref]
        if _incoherent_size(tr, ref_cloud, config, out):
            continue
        world = {t: G.transform(cam_to_ref[t], np.median(c, 0)[None])[0] for t, c in clouds.items()}
        records.append(TrackRecord(tr, fused, clouds, ref, ref_cloud, world, robust_endpoint_displacement(world)))
    return records


def _track_clouds(tr: ObjectTrack, wp: WindowPerception, track_depths: np.ndarray, K: np.ndarray,
                  cam_to_ref: np.ndarray, config: PlotConfig,
                  rng: np.random.Generator) -> tuple[FusedObject, dict[int, np.ndarray]]:
    """The fused object of one track and its non-empty cloud in each frame (camera t, m)."""
    g = wp.grounding
    span = list(range(min(tr.observations), max(tr.observations) + 1))
    masks_at = {t: wp.instances[t].masks[k] for t, k in tr.observations.items()}
    qidx = np.concatenate([g.object_queries.get((t, k), np.zeros(0, np.int64))
                           for t, k in tr.observations.items()]).astype(np.int64)
    op = object_points(qidx, g.tracks.tracks, g.tracks.visibility, track_depths, K, masks_at)
    lifted = {t: _lift(m, wp.depths[t], K, config.fusion, rng) for t, m in masks_at.items()}
    seed = config.seed + 1000 * tr.track_id
    if config.object_sim3 and config.camera_sim3 and config.fusion.object_scale == "camera":
        fused = _fuse_in_camera_scale(op, tr.observations, span, lifted, cam_to_ref, config, seed)
    else:
        fused = fuse_object(op, tr.observations, span, lifted, config.fusion, config.outliers,
                            with_scale=config.object_sim3, seed=seed, cam_to_ref=cam_to_ref)
    if config.fusion.enabled:
        clouds = {t: fused.points_in(t) for t in span if t in fused.to_ref}
    else:
        clouds = {t: remove_outliers(p, config.outliers) for t, p in lifted.items()}
    return fused, {t: c for t, c in clouds.items() if len(c)}


def camera_scales(cam_to_ref: np.ndarray) -> np.ndarray:
    """(T,) the scale of each camera registration (T,4,4): s_t = cbrt(det(R)) of cam_to_ref[t]'s 3x3
    (1 under SE(3)); s_t x frame t's points are in the reference frame's depth scale."""
    return np.cbrt(np.maximum(np.linalg.det(np.asarray(cam_to_ref, float)[:, :3, :3]), 1e-12))


def _fuse_in_camera_scale(op: ObjectPoints, observations: dict[int, int], span: list[int],
                          lifted: dict[int, np.ndarray], cam_to_ref: np.ndarray, config: PlotConfig,
                          seed: int) -> FusedObject:
    """Eq. 6 and 8 with the camera's Sim(3) scale (``fusion.object_scale="camera"``): every frame's
    object points (camera t, m) are scaled by s_t (:func:`camera_scales`) about the camera centre,
    where a per-frame depth scale acts, registered with SE(3) and fused; the returned ``to_ref[t]``
    maps camera t's own points (so ``points_in(t)`` is in frame t's depth scale, as its depth map)."""
    s = camera_scales(cam_to_ref)
    op_s = dataclasses.replace(op, points=op.points * s[:, None, None])
    lifted_s = {t: p * s[t] for t, p in lifted.items()}
    cam_s = np.array(cam_to_ref, float)
    cam_s[:, :3, :3] /= s[:, None, None]
    fused = fuse_object(op_s, observations, span, lifted_s, config.fusion, config.outliers, with_scale=False,
                        seed=seed, cam_to_ref=cam_s)
    # to_ref[t] = S_r^-1 @ M @ S_t maps camera t's own points to camera r's own (scale s_t / s_r)
    S = {t: np.diag([s[t], s[t], s[t], 1.0]) for t in range(len(s))}
    r = fused.ref
    to_ref = {t: np.diag([1 / s[r]] * 3 + [1.0]) @ M @ S[t] for t, M in fused.to_ref.items()}
    return dataclasses.replace(fused, points_ref=fused.points_ref / s[r], to_ref=to_ref, frame_points=lifted)


def _lift(mask: np.ndarray, depth: np.ndarray, K: np.ndarray, fusion: FusionConfig,
          rng: np.random.Generator) -> np.ndarray:
    """A mask's pixels lifted for fusion and box fitting (fusion.py's ``lift_mask`` with the section's values)."""
    return lift_mask(mask, depth, K, erode=fusion.mask_erode, max_points=fusion.points_per_frame,
                     depth_gate=fusion.depth_gate, rng=rng)


def _incoherent_size(tr: ObjectTrack, ref_cloud: np.ndarray, config: PlotConfig, out: WindowLabels) -> bool:
    """The memory's size check (``memory.discard_incoherent``): a cloud wider than ``incoherent_max_size``
    is not one object. Clouds under ``boxes.min_box_points`` are not judged (their box is a prior)."""
    memory = config.memory
    if not memory.discard_incoherent or len(ref_cloud) < config.boxes.min_box_points:
        return False
    ext = np.percentile(ref_cloud, 98, 0) - np.percentile(ref_cloud, 2, 0)
    if not ext.max() > memory.incoherent_max_size:
        return False
    out.log.append(f"track {tr.track_id} ({tr.cls}): fused cloud {ext.max():.1f} m across > "
                   f"{memory.incoherent_max_size} m: incoherent, discarded")
    out.stats["gom_incoherent_size"] = out.stats.get("gom_incoherent_size", 0) + 1
    return True


def assign_yaws(records: Sequence[TrackRecord], cam_to_ref: np.ndarray, motion: MotionConfig,
                stats: dict[str, float]) -> None:
    """Motion state and per-frame yaw of every record (Eq. 5-7), set on the records.

    Moving objects first: their world headings resolve the 180 deg ambiguity of static objects of
    the same class (motion.py's module docstring); ``stats`` counts static headings set by shape,
    static axes by kind (``static_axis_clear`` / ``_face`` / ``_ambiguous``) and creeping objects.
    """
    moving_heads: dict[str, list[float]] = {}
    for rec in records:
        rec.moving = rec.displacement > motion.moving_displacement and len(rec.world) >= 2
        if rec.moving:
            yw = trajectory_yaw_world(rec.world, motion.yaw_smoothing_frames)
            rec.yaws = {t: yaw_world_to_camera(yw[t], cam_to_ref[t]) for t in rec.clouds if t in yw}
            moving_heads.setdefault(rec.track.cls, []).append(float(np.median(list(yw.values()))))
    ego = ego_heading(cam_to_ref)
    for rec in records:
        if rec.moving:
            continue
        creep = creep_heading(rec.world, motion.creep_min_displacement, motion.creep_min_consistency) \
            if motion.creep_cue else None
        if creep is not None:
            stats["static_creeping"] = stats.get("static_creeping", 0) + 1
        ry_w = static_heading(rec.ref_cloud, rec.track.cls, cam_to_ref[rec.ref], motion,
                              moving_heads.get(rec.track.cls, []), ego, stats, creep=creep)
        rec.yaws = {t: yaw_world_to_camera(ry_w, cam_to_ref[t]) for t in rec.clouds}


def static_heading(ref_cloud: np.ndarray, cls: str, ref_cam_to_ref: np.ndarray, motion: MotionConfig,
                   moving_heads: Sequence[float], ego: float, stats: dict[str, float],
                   creep: float | None = None) -> float:
    """World heading (KITTI ry in the reference camera, radians) of a static object.

    The axis from its cloud (``ref_cloud`` (n,3) in the camera ``ref_cam_to_ref`` maps to the
    reference camera; ``static_axis``); the heading by the car's shape where
    ``motion.static_shape_cue`` and the score clear the margin (with ``motion.face_axis``, only
    where a side is in view: a face or a blob has no height profile along its length), else
    (``resolve_static_flip``) toward its own creep ``creep`` (world ry of ``motion.creep_heading``, None when it does not
    creep) where that lies within 30 deg of the axis, else toward the first moving heading of its
    class on the same axis (within 30 deg), else toward the ego travel ``ego`` (world ry).
    """
    ry_ref = static_yaw(ref_cloud, motion.static_yaw, motion.lshape_trim)
    ry_ref, kind = static_axis(ref_cloud, ry_ref, cls, ref_cam_to_ref, motion, creep, ego, stats)
    # the shape cue reads the height profile along the length: a face or a blob shows no length
    readable = kind in (None, "clear")
    rear = car_rear_score(ref_cloud, ry_ref) if motion.static_shape_cue and cls == "Car" and readable else 0.0
    if rear > motion.shape_cue_margin:
        ry_ref = G.wrap_angle(ry_ref + np.pi)
    ry_w = yaw_camera_to_world(ry_ref, ref_cam_to_ref)
    if abs(rear) > motion.shape_cue_margin:
        stats["static_heading_by_shape"] = stats.get("static_heading_by_shape", 0) + 1
    elif motion.resolve_static_flip:
        refdir = ego
        near = [m for m in ([creep] if creep is not None else []) + list(moving_heads)
                if abs(G.wrap_angle(2 * (m - ry_w))) < 2 * np.radians(30)]  # same axis, either heading
        if near:
            refdir = near[0]
        ry_w = resolve_flip(ry_w, refdir)
    return ry_w


def static_axis(cloud: np.ndarray, ry_ref: float, cls: str, ref_cam_to_ref: np.ndarray, motion: MotionConfig,
                creep: float | None, ego: float, stats: dict[str, float]) -> tuple[float, str | None]:
    """The length axis (folded KITTI ry in the cloud's camera) of a static object's ``cloud`` (n,3)
    with the axis ``ry_ref`` from ``static_yaw``, and the kind of view (``motion.face_axis``'s
    ``"clear"``, ``"face"`` or ``"ambiguous"``; None where the rule is off or has no width for ``cls``).

    With ``motion.face_axis`` and a width for ``cls`` in ``motion.face_max_width``, the visible faces
    decide (``plot_train.plot.motion.face_axis``): a side longer than the width keeps its axis, a thin face gives
    its normal; a compact cloud, which the geometry cannot settle, takes (``axis_tie_cue``) of its
    two axes the one nearer its own creep direction ``creep`` (world ry) when it creeps, else the
    ego travel ``ego`` (world ry): the cue only ever chooses between the geometry's two axes, and
    never overrides a clear side or a face. ``stats`` counts the kinds.
    """
    if not motion.face_axis or cls not in motion.face_max_width or len(cloud) < 3:
        return ry_ref, None
    ry, kind = face_axis(cloud, ry_ref, motion.face_max_width[cls], motion.face_max_depth_ratio)
    stats[f"static_axis_{kind}"] = stats.get(f"static_axis_{kind}", 0) + 1
    if kind == "ambiguous" and motion.axis_tie_cue:
        ry = nearer_axis(ry, yaw_world_to_camera(creep if creep is not None else ego, ref_cam_to_ref))
    return ry, kind


def static_yaw(points: np.ndarray, method: str, trim: float = 0.0) -> float:
    """Yaw axis (folded, the heading is resolved later) of a static object's cloud: PCA, L-shape or auto
    (``trim``: the L-shape rectangle's percentile, ``motion.lshape_fit``)."""
    if len(points) < 3:
        return 0.0
    if method == "pca":
        return G.pca_yaw(points)
    fit = lshape_fit(points, trim=trim)
    if method == "lshape" or fit.on_sides >= AUTO_LSHAPE_MIN_ON_SIDES:
        return fit.ry
    return G.pca_yaw(points)  # "auto": a smeared cloud has no clean sides; PCA's axis is steadier there


# "auto" static yaw: L-shape fit when at least this share of the points lies on the rectangle's
# sides (a crisp cloud, e.g. clean depth), else PCA (measured on the sim presets, docs/bench/plot.md)
AUTO_LSHAPE_MIN_ON_SIDES = 0.5


# ---------------------------------------------------------------------------------- boxes
def add_track_boxes(out: WindowLabels, records: Sequence[TrackRecord], instances: Sequence[Instances],
                    K: np.ndarray, image_wh: tuple[int, int], config: PlotConfig, *, return_clouds: bool,
                    ground: dict[int, GroundPlane] | None, cam_ok: np.ndarray | None = None,
                    depths: np.ndarray | None = None) -> None:
    """Fit and append every record's boxes to ``out`` (frames of size ``image_wh`` = (width, height) px),
    with its TrackSummary and, with ``return_clouds``, its cloud; ``ground``: the frames' road planes
    (``boxes.ground_bottom``) or None. With ``boxes.project_fused``, also the fused object placed in the
    other frames (:mod:`plot_train.plot.projection`): ``cam_ok`` (T,) which frames' camera motion is
    registered (None: all), ``depths`` (T, H, W) metres for the occlusion test (None: no test)."""
    clouds_out: dict[int, tuple[int, np.ndarray]] | None = {} if return_clouds else None
    T = len(out.frame_ids)
    seen = _ProjectionInputs(np.ones(T, bool) if cam_ok is None else np.asarray(cam_ok, bool), depths)
    for rec in records:
        tr = rec.track
        if _add_boxes_of(out, rec, instances, K, image_wh, config, ground, seen) == 0:
            out.log.append(f"track {tr.track_id} ({tr.cls}): no box in view in any frame")
            continue
        out.tracks.append(TrackSummary(tr.track_id, tr.cls, tr.score, bool(rec.moving), float(rec.displacement),
                                       int(rec.ref), int(len(rec.ref_cloud)), sorted(tr.observations),
                                       sorted(set(rec.fused.flags))))
        if clouds_out is not None:
            clouds_out[tr.track_id] = (int(rec.ref), np.asarray(rec.ref_cloud))
    out.clouds = clouds_out


@dataclass
class _ProjectionInputs:
    """What placing the fused object in other frames needs of the window: registered camera frames
    (T,) and the depth maps (T, H, W) metres, or None."""

    cam_ok: np.ndarray
    depths: np.ndarray | None


def _add_boxes_of(out: WindowLabels, rec: TrackRecord, instances: Sequence[Instances], K: np.ndarray,
                  image_wh: tuple[int, int], config: PlotConfig, ground: dict[int, GroundPlane] | None,
                  projection: _ProjectionInputs | None = None) -> int:
    """Append one record's boxes in view to ``out`` (and, with ``boxes.project_fused`` and
    ``projection``, the placed ones of :func:`_add_projected`); returns how many. ``ground``: the
    frames' road planes or None."""
    tr = rec.track
    boxes = fit_track_boxes(rec.clouds, rec.yaws, tr.cls, config.boxes, pad_px=config.fusion.mask_erode,
                            fy=float(K[1, 1]), ground=ground)
    n_objs = 0
    for t, b in sorted(boxes.items()):
        observed = t in tr.observations
        # observed: geometric mean of the track's and this frame's detection score (ranks frames
        # within a track, which the AP's score sweep needs); recovered: the track score, discounted
        score = float(np.sqrt(tr.score * float(instances[t].scores[tr.observations[t]]))) if observed \
            else tr.score * config.boxes.recovered_score_factor
        obj = to_kitti(b, tr.cls, score, K, *image_wh)
        if obj is None:
            continue
        fl = list(b.flags) + list(rec.fused.flags) + ([] if observed else [BoxFlag.RECOVERED]) + \
            ([BoxFlag.FEW_POINTS] if len(rec.clouds[t]) < config.boxes.min_box_points else [])
        src = instances[t].source
        if observed and src is not None:
            # how this frame's mask was made (e.g. the boxes segmenter: depth_mode / eroded_box)
            fl.append(BoxFlag.mask(src[tr.observations[t]]))
        out.add_box(t, obj, tr.track_id, MotionState.of(rec.moving), sorted(set(fl)))
        n_objs += 1
    if config.boxes.project_fused and projection is not None and boxes:
        n_objs += _add_projected(out, rec, boxes, K, image_wh, config, projection)
    return n_objs


def _add_projected(out: WindowLabels, rec: TrackRecord, boxes: dict, K: np.ndarray, image_wh: tuple[int, int],
                   config: PlotConfig, projection: _ProjectionInputs) -> int:
    """Append the record's fused object placed in the frames without a box (plot/projection.py), where
    it can be labeled; flagged ``projected``, scored like a recovered box. Returns how many."""
    from plot_train.plot import projection as P

    bc = config.boxes
    clouds = {t: rec.clouds[t] for t in boxes}
    if rec.moving:
        placed_boxes = P.place_moving(boxes, clouds, out.cam_to_ref, projection.cam_ok)
    else:  # trusted as far as its observed drift (m / frame over its boxed span) allows
        drift = float(rec.displacement) / max(1, max(boxes) - min(boxes))
        placed_boxes = P.place_static(boxes, clouds, out.cam_to_ref, projection.cam_ok, drift, bc.projected_max_drift)
    n = 0
    for t, placed in sorted(placed_boxes.items()):
        if not P.labelable(placed.box, K, image_wh, bc.projected_min_visible, bc.projected_min_height):
            continue
        seen = 1.0 if projection.depths is None else P.seen_share(placed.cloud, projection.depths[t], K)
        if seen < bc.projected_min_unoccluded:
            continue
        obj = to_kitti(placed.box, rec.track.cls, rec.track.score * bc.recovered_score_factor, K, *image_wh)
        if obj is None:
            continue
        obj.occluded = P.occlusion_level(seen)
        # the source box's flags (a size prior there is one here) and the track's, and where it came from
        flags = sorted(set(list(boxes[placed.source].flags) + list(rec.fused.flags) + [BoxFlag.PROJECTED]))
        out.add_box(t, obj, rec.track.track_id, MotionState.of(rec.moving), flags)
        n += 1
    return n


# ---------------------------------------------------------------------------------- baseline
def single_frame_baseline(frame: Frame, perception: Perception, config: PlotConfig | None = None) -> WindowLabels:
    """One frame, no memory, no fusion: a PCA box per detection on that frame's pseudo-LiDAR.

    Uses the same lifting, outlier filter, static yaw (flip toward the camera's +z axis) and box
    fit as ``label_window``. Every detection of the segmenter is kept (there is no memory to apply tau).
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
    ego = ego_heading(np.eye(4)[None])
    ground = frame_ground_planes(depth[None], [inst], K, config.boxes, config.seed) \
        if config.boxes.ground_bottom else None
    for k in range(len(inst)):
        pts = remove_outliers(_lift(inst.masks[k], depth, K, config.fusion, rng), config.outliers)
        if len(pts) == 0:
            out.log.append(f"detection {k}: no valid depth on its mask")
            continue
        ry = static_yaw(pts, config.motion.static_yaw, config.motion.lshape_trim)
        if config.motion.resolve_static_flip:
            ry = resolve_flip(ry, ego)
        cls = inst.classes[k]
        boxes = fit_track_boxes({0: pts}, {0: ry}, cls, config.boxes, pad_px=config.fusion.mask_erode,
                                fy=float(K[1, 1]), ground=ground)
        if 0 not in boxes:
            continue
        obj = to_kitti(boxes[0], cls, float(inst.scores[k]), K, w, h)
        if obj is None:
            continue
        out.add_box(0, obj, k, MotionState.STATIC, sorted(set(boxes[0].flags + [BoxFlag.SINGLE_FRAME])))
    return out
