"""PLOT's hyper-parameters: one frozen, validated section per stage, plus the window-wide values.

Defaults follow the paper's appendix "Hyperparameters for Pseudo-labeling" (PLOT.tex, ~l. 658):
20-frame windows, track visibility 0.6 for camera motion, background depth <= 50 m, Hungarian
IoU 0.4, an entry unmatched for 4 frames has left, tracklets under 5 frames dropped, moving when
the world displacement exceeds 2 m, SE(3) by default with Sim(3) as an option. Everything else
(sample counts, RANSAC thresholds, the outlier filter) is ours and documented field by field.

Layout. ``PlotConfig`` holds what every stage shares (``window``, ``prompts``, ``seed`` and
``with_scale``: the Sim(3) term models a drift of the depth's scale, which the camera's and the
objects' registrations must both absorb; ``camera.with_scale`` / ``fusion.with_scale`` switch one of
them alone, for the ablation, and ``camera_sim3`` / ``object_sim3`` say what each stage gets) and one section per stage, each read by that stage alone:

    grounding  query sampling (Sec. 3.1)                  grounding.ground_window
    camera     camera motion (Eq. 4)                      camera_motion.estimate_camera_motion
    memory     Global Object Memory (Sec. 3.3)            memory.run_memory
    fusion     object registration and fusion (Eq. 6, 8)  fusion.fuse_object
    outliers   the point-cloud outlier filter             fusion.remove_outliers
    motion     motion state and yaw (Eq. 5, 7)            pipeline (the yaw stage)
    boxes      box fitting and box scores                 boxes.fit_track_boxes

``motion`` is a seventh section: the yaw and moving/static fields are read by none of the other six.

Serialised form. ``to_dict()`` is *flat* (one key per field, in ``FLAT_ORDER``): the label cache
key, the sidecars and the reports hold it, so its keys, order and values never change. A section
field's flat key is its name, or the name in its ``flat`` metadata where the flat key carries the
section's prefix (``camera.ransac_threshold`` <-> ``camera_ransac_threshold``, ``fusion.enabled``
<-> ``fusion``). ``from_dict`` / ``from_yaml`` read flat keys, sections (``camera: {...}``) or a mix;
``replace`` takes flat keys or whole section objects.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

OUTLIER_FILTERS = ("statistical", "radius", "dbscan", "none")
STATIC_YAW_METHODS = ("pca", "lshape", "auto")
COMPLETION_RULES = ("fraction", "one_sided")
TRACK_VISIBILITY = ("window", "pair")
DEPTH_NOISE_MODELS = ("relative", "absolute", "auto")
SPARSE_DEPTH_FILLS = ("nearest", "triangles")
LINK_RULES = ("pair", "consistent")
ASSOCIATION_RULES = ("memory", "naive")
OBJECT_SCALES = ("camera", "own")


def _flat(default: Any, name: str) -> Any:
    """A section field whose flat key (``PlotConfig.to_dict``) is ``name``."""
    return field(default=default, metadata={"flat": name})


def _flat_name(cls: type, attr: str) -> str:
    return next(f.metadata.get("flat", f.name) for f in dataclasses.fields(cls) if f.name == attr)


def _bad(section: Any, attr: str, why: str) -> None:
    cls = type(section)
    qualified = f"{cls.SECTION}.{attr}" if hasattr(cls, "SECTION") else attr
    flat = _flat_name(cls, attr)
    raise ValueError(f"{cls.__name__}: field '{qualified}' (flat key '{flat}') = {getattr(section, attr)!r}: {why}")


def _check_at_least_one(section: Any, *attrs: str) -> None:
    for a in attrs:
        if int(getattr(section, a)) < 1:
            _bad(section, a, "must be >= 1")


def _check_unit_interval(section: Any, *attrs: str) -> None:
    for a in attrs:
        if not 0.0 <= float(getattr(section, a)) <= 1.0:
            _bad(section, a, "must lie in [0, 1]")


def _check_positive(section: Any, *attrs: str) -> None:
    for a in attrs:
        if float(getattr(section, a)) <= 0:
            _bad(section, a, "must be > 0")


@dataclass(frozen=True)
class GroundingConfig:
    """Query sampling of temporal grounding (Sec. 3.1). Units: pixels, counts, frames."""

    SECTION = "grounding"
    object_points: int = 48  # query points sampled inside each predicted mask, per frame
    object_mask_erode: int = 1  # px; query points avoid the mask boundary (depth bleeding)
    background_points: int = 600  # background queries in total over the window
    background_query_every: int = 5  # background queries are sampled every N frames (and at frame 0)
    background_margin: int = 8  # px; background queries keep this far from any object mask
    background_exclude_boxes: bool = True  # and out of every instance's whole 2D box (real traffic)

    def __post_init__(self) -> None:
        _check_at_least_one(self, "object_points", "background_query_every")


@dataclass(frozen=True)
class CameraConfig:
    """Camera motion from background tracks (Sec. 3.2, Eq. 4). Units: metres, counts."""

    SECTION = "camera"
    visibility_threshold: float = 0.6  # min fraction of the window a background track is visible in
    background_max_depth: float = 50.0  # m; background points deeper than this are left out
    ransac_threshold: float = _flat(0.3, "camera_ransac_threshold")  # m
    ransac_iterations: int = _flat(200, "camera_ransac_iterations")
    min_common: int = _flat(30, "camera_min_common")  # tracks shared with the reference to register directly
    # issue 14 (camera_motion.py's docstring says how each works; docs/bench/real_labels.md what each bought):
    # "window": a track counts if visible in >= visibility_threshold of the window; "pair": the paper's
    # V alone (visible, with usable depth, in both frames of the pair)
    track_visibility: str = _flat("pair", "camera_track_visibility")
    # the depth's error model, which sets the fit's weights and RANSAC floor: "relative" (monocular, the
    # error grows with depth: weights 1/z, ransac_threshold), "absolute" (LiDAR, centimetres at any range:
    # uniform weights, ransac_threshold_absolute), "auto": absolute on sparse depth, relative on dense
    depth_noise: str = _flat("relative", "camera_depth_noise")
    ransac_threshold_absolute: float = _flat(0.1, "camera_ransac_threshold_absolute")  # m
    static_ground: bool = _flat(False, "camera_static_ground")  # the motion is the ground tracks'
    ground_band: float = _flat(0.25, "camera_ground_band")  # m; a ground track is this close to the plane
    exclude_object_tracks: bool = _flat(False, "camera_exclude_object_tracks")  # in an object's region
    # how track pixels get depth from sparse depth (projected LiDAR): "nearest" return within 4 px, or
    # "triangles": inverse depth interpolated over the returns' Delaunay triangles no longer than
    # triangle_max_edge px whose depths differ by under triangle_depth_ratio (nearest elsewhere)
    sparse_depth: str = _flat("triangles", "camera_sparse_depth")
    triangle_max_edge: float = _flat(12.0, "camera_triangle_max_edge")  # px
    triangle_depth_ratio: float = _flat(1.25, "camera_triangle_depth_ratio")  # max / min depth of a triangle
    # windows chained with their 2-frame link as registered ("pair") or with the one of (link, the step
    # before, the step after) that agrees with the other two ("consistent", sequence.consistent_link)
    link_rule: str = _flat("consistent", "camera_link_rule")
    # issue 15: Sim(3) for the camera's registrations alone (PlotConfig.with_scale: camera and objects)
    with_scale: bool = _flat(False, "camera_with_scale")

    def __post_init__(self) -> None:
        _check_at_least_one(self, "ransac_iterations")
        _check_unit_interval(self, "visibility_threshold")
        _check_positive(self, "background_max_depth", "ransac_threshold", "ransac_threshold_absolute", "ground_band",
                        "triangle_max_edge")
        for attr, known in (("track_visibility", TRACK_VISIBILITY), ("depth_noise", DEPTH_NOISE_MODELS),
                            ("sparse_depth", SPARSE_DEPTH_FILLS), ("link_rule", LINK_RULES)):
            if getattr(self, attr) not in known:
                _bad(self, attr, f"expected one of {known}")
        if not float(self.triangle_depth_ratio) >= 1.0:
            _bad(self, "triangle_depth_ratio", "must be >= 1 (max over min depth)")


@dataclass(frozen=True)
class MemoryConfig:
    """Global Object Memory (Sec. 3.3): matching, entering and leaving, clean-up checks.

    Units: IoU and fractions in [0, 1], metres, frames. ``discard_incoherent`` also drops a track
    whose fused cloud spans more than ``incoherent_max_size`` (checked after fusion).
    """

    SECTION = "memory"
    hungarian_iou: float = 0.4  # appendix: IoU threshold tracked vs predicted mask
    min_tracked_points: int = 3  # visible tracked points needed to draw a tracked mask (convex hull)
    tau: float = 0.5  # a detection opens a new entry only with score > tau
    max_missed: int = 4  # appendix: unmatched for 4 consecutive frames -> left
    min_track_length: int = 5  # appendix: tracklets shorter than 5 frames are dropped
    class_vote: bool = _flat(True, "gom_class_vote")
    merge_duplicates: bool = _flat(True, "gom_merge_duplicates")
    relink: bool = _flat(True, "gom_relink")
    discard_incoherent: bool = _flat(True, "gom_discard_incoherent")
    merge_iou: float = 0.5  # tracked-mask IoU of two entries at a shared frame to call them one
    merge_min_fraction: float = 0.5  # ... at this fraction of their shared frames
    # issue 15: entries shorter than min_track_length take part in the merge (True, before) or are
    # dropped before it (False): docs/bench/plot.md, "The GOM's extras"
    merge_short: bool = _flat(True, "gom_merge_short")
    relink_distance: float = 2.0  # m; a left entry revives if a detection's 3D centre is this close
    incoherent_max_size: float = 12.0  # m; a fused cloud larger than this is not one object
    incoherent_depth_jump: float = 0.35  # relative depth jump of an entry's centre between matched frames
    # issue 15: "memory" (the GOM's forward pass) or "naive": frame-to-frame tracking, each entry drawn
    # from its mask of the previous frame only, ended when unmatched (memory.py's docstring)
    association: str = _flat("memory", "gom_association")

    def __post_init__(self) -> None:
        _check_at_least_one(self, "max_missed", "min_track_length")
        _check_unit_interval(self, "hungarian_iou", "tau", "merge_iou", "merge_min_fraction")
        if self.association not in ASSOCIATION_RULES:
            _bad(self, "association", f"expected one of {ASSOCIATION_RULES}")
        if self.association == "naive" and self.relink:
            _bad(self, "relink", "naive association keeps no lost entry to re-link: set gom_relink false "
                                 "(preset naive_association)")


@dataclass(frozen=True)
class FusionConfig:
    """Object registration (Eq. 6) and trajectory-guided shape fusion (Eq. 8). Units: metres, pixels."""

    SECTION = "fusion"
    enabled: bool = _flat(True, "fusion")
    static_ego_registration: bool = True  # frames where the object's points fit the ego-motion use it
    # frames spread over the track tried as its reference (plus the frame with the most points); the
    # one with the least total registration error wins (Eq. 8)
    ref_candidates: int = _flat(3, "fusion_ref_candidates")
    points_per_frame: int = _flat(400, "fusion_points_per_frame")  # cap of lifted mask points per frame
    mask_erode: int = _flat(1, "fusion_mask_erode")  # px, so depth edges do not bleed into the cloud
    # m (+10 % of the depth): mask pixels this far from the mask's median depth are background seen
    # through the mask's edge, not the object
    depth_gate: float = 4.0
    object_ransac_threshold: float = 0.25  # m
    object_ransac_iterations: int = 60
    object_yaw_only: bool = True  # object registrations keep yaw + translation only (ground motion)
    ego_relative_gate: float = 0.05  # static check: points fit the ego-motion within 5 % of their depth
    object_min_common: int = 6  # tracked object points shared by two frames to register them
    # issue 15: Sim(3) for the objects' registrations (Eq. 6) alone (PlotConfig.with_scale: both)
    with_scale: bool = _flat(False, "object_with_scale")
    # where a Sim(3) object registration's scale comes from when the camera's are Sim(3) too: "camera",
    # the camera's scale of each frame (the depth's scale is one per frame; hundreds of background
    # points across 50 m fix it, a car's few noisy points do not: docs/bench/plot.md), the rotation and
    # translation fitted; "own": each pair's Umeyama scale from the object's points (before issue 15)
    object_scale: str = _flat("camera", "object_scale")

    def __post_init__(self) -> None:
        _check_at_least_one(self, "ref_candidates", "object_ransac_iterations")
        if self.object_scale not in OBJECT_SCALES:
            _bad(self, "object_scale", f"expected one of {OBJECT_SCALES}")
        _check_positive(self, "object_ransac_threshold")


@dataclass(frozen=True)
class OutlierConfig:
    """The Open3D outlier filter of lifted and fused clouds. Units: metres, counts."""

    SECTION = "outliers"
    method: str = _flat("statistical", "outlier_filter")  # one of OUTLIER_FILTERS
    statistical_neighbors: int = 20
    statistical_std_ratio: float = 2.0
    radius_radius: float = 0.5  # m
    radius_min_points: int = 5
    dbscan_eps: float = 0.6  # m
    dbscan_min_points: int = 5

    def __post_init__(self) -> None:
        _check_positive(self, "dbscan_eps", "radius_radius")
        if self.method not in OUTLIER_FILTERS:
            _bad(self, "method", f"must be one of {OUTLIER_FILTERS}")


def _face_widths() -> dict[str, float]:
    # widest back / front of the class (KITTI car widths 1.4-1.9 m; a cyclist's back ~0.6 m,
    # its side 1.8 m): a face no wider than this may be a back or a front; pedestrians have no rule
    return {"Car": 2.0, "Cyclist": 1.0}


@dataclass(frozen=True)
class MotionConfig:
    """Motion state and yaw (Eq. 5-7). Units: metres, frames, radians."""

    SECTION = "motion"
    moving_displacement: float = 2.0  # m; appendix: moving when displacement exceeds this
    yaw_smoothing_frames: int = 3  # half-width of the local fit of the world trajectory direction
    static_yaw: str = "auto"  # "pca" (paper), "lshape" (BEV rectangle fit), "auto": lshape on crisp clouds else pca
    resolve_static_flip: bool = True  # static yaw's 180 deg ambiguity: align with traffic / ego travel
    # Project addition, off by default (checked on the synthetic world only, docs/bench/plot.md): a
    # static car's heading from its shape (motion.car_rear_score) where the score passes the margin,
    # the traffic / ego rule above elsewhere.
    static_shape_cue: bool = False
    shape_cue_margin: float = 1.0  # |car_rear_score| needed to decide by shape
    # Static headings of one-face and partial clouds (issue 14; motion.lshape_fit, face_axis,
    # creep_heading; pipeline.static_heading). All four switches off is the behaviour before them.
    lshape_trim: float = 5.0  # percent: the L-shape rectangle's sides at these percentiles (0: min / max)
    face_axis: bool = True  # a cloud with no side longer than face_max_width: a thin one is a back / front
    # face (its normal is the length axis), a compact one is ambiguous (the cues below pick the axis)
    face_max_width: dict[str, float] = field(default_factory=_face_widths)  # m per class; others: no rule
    face_max_depth_ratio: float = 0.5  # a face: depth <= this x its width
    axis_tie_cue: bool = True  # ambiguous clouds: the axis nearer the creep direction, else the ego travel
    creep_cue: bool = True  # a static object that creeps consistently: its direction picks ambiguous axes
    creep_min_displacement: float = 0.5  # m over the window (below moving_displacement: still static)
    creep_min_consistency: float = 0.9  # correlation of the position along the creep with time

    def __post_init__(self) -> None:
        widths = {str(k): float(v) for k, v in dict(self.face_max_width).items()}
        object.__setattr__(self, "face_max_width", widths)
        _check_positive(self, "moving_displacement", "face_max_depth_ratio", "creep_min_displacement")
        if float(self.shape_cue_margin) < 0:
            _bad(self, "shape_cue_margin", "must be >= 0")
        if self.static_yaw not in STATIC_YAW_METHODS:
            _bad(self, "static_yaw", "must be 'pca', 'lshape' or 'auto'")
        if not 0.0 <= float(self.lshape_trim) < 50.0:
            _bad(self, "lshape_trim", "must be a percentile in [0, 50)")
        if any(not v > 0 for v in widths.values()):
            _bad(self, "face_max_width", "every class's width must be > 0 m")
        if not -1.0 <= float(self.creep_min_consistency) <= 1.0:
            _bad(self, "creep_min_consistency", "must be a correlation in [-1, 1]")


def _kitti_size_priors() -> dict[str, tuple[float, float, float]]:
    return {"Car": (1.52, 1.63, 3.88), "Pedestrian": (1.76, 0.66, 0.84), "Cyclist": (1.74, 0.60, 1.76)}


@dataclass(frozen=True)
class BoxConfig:
    """Box fitting (boxes.py) and the scores of boxes. Units: percentiles, counts, metres."""

    SECTION = "boxes"
    extent_low: float = 5.0  # percentile, horizontal extents (l, w): fused monocular clouds smear along rays
    extent_high: float = 95.0  # percentile
    height_low: float = 1.0  # percentile, height (top)
    height_high: float = 99.0  # percentile, height (bottom = the cloud's lowest points)
    min_box_points: int = 10  # fewer points -> prior fallback (flagged) or no box
    size_prior_fallback: bool = True
    # an incomplete w / l axis (see ``completion``) takes the prior's extent, the box growing away from the
    # camera (flagged size_prior_axis); ``flat_axis_fraction`` is the share of the prior under which an
    # axis is incomplete for completion "fraction" (the rule before issue 14)
    complete_flat_axes: bool = True
    flat_axis_fraction: float = 0.6
    # (h, w, l) m, KITTI class means; used only for too-sparse clouds and incomplete axes
    size_priors: dict[str, tuple[float, float, float]] = field(default_factory=_kitti_size_priors)
    recovered_score_factor: float = 0.8  # score of a box in a frame where the detector missed it
    # the fused object placed in the window's frames where it has no box (plot/projection.py): static
    # objects by the camera motion, moving ones between two of their boxes; kept where the projected
    # 2D box keeps projected_min_visible of its area in the image, is projected_min_height px tall and
    # projected_min_unoccluded of the cloud is not behind the frame's depth
    project_fused: bool = True
    projected_min_visible: float = 0.5  # share of the projected 2D box's area inside the image
    projected_min_height: float = 25.0  # px, the clipped 2D box (KITTI's smallest evaluated height)
    projected_min_unoccluded: float = 0.3  # share of the cloud's points not hidden by nearer depth
    projected_max_drift: float = 0.5  # m: a static object is placed while drift rate x frames stays under it

    # Placement from partial clouds (issue 14, docs/bench/real_labels.md; boxes.py's docstring):
    # the faces that look at the camera stay on their points, the unseen extent lies behind them
    anchor_visible_faces: bool = True
    # when complete_flat_axes completes an axis: "fraction" (under flat_axis_fraction of the prior) or
    # "one_sided" (shorter than the prior and only its near face ever in view)
    completion: str = "one_sided"
    # the bottom goes down to the frame's road plane (plot/ground.py) when the lowest points are above it
    ground_bottom: bool = True
    ground_max_gap: float = 0.5  # m; a higher bottom is left alone (the plane is not this object's road)
    ground_radius: float = 5.0  # m; the road must be seen this near the box (x-z) ...
    ground_min_support: int = 20  # ... by at least this many of the plane's inlier points
    ground_inlier: float = 0.1  # m; RANSAC inlier distance of the road plane
    ground_max_tilt: float = 10.0  # deg; the road's normal is within this of the camera's up axis

    def __post_init__(self) -> None:
        _check_unit_interval(self, "projected_min_visible", "projected_min_unoccluded")
        if not self.projected_min_height >= 0:
            _bad(self, "projected_min_height", "must be >= 0 px")
        if not self.projected_max_drift >= 0:
            _bad(self, "projected_max_drift", "must be >= 0 m")
        if self.completion not in COMPLETION_RULES:
            _bad(self, "completion", f"must be one of {COMPLETION_RULES}")
        _check_positive(self, "ground_max_gap", "ground_radius", "ground_inlier")
        _check_at_least_one(self, "ground_min_support")
        if not 0 < float(self.ground_max_tilt) < 90:
            _bad(self, "ground_max_tilt", "must lie in (0, 90) degrees")
        priors = {str(k): tuple(float(x) for x in v) for k, v in dict(self.size_priors).items()}
        object.__setattr__(self, "size_priors", priors)
        if not 0 <= self.extent_low < self.extent_high <= 100:
            _bad(self, "extent_low", "need 0 <= extent_low < extent_high <= 100")
        if not 0 <= self.height_low < self.height_high <= 100:
            _bad(self, "height_low", "need 0 <= height_low < height_high <= 100")
        for k, v in priors.items():
            if len(v) != 3 or min(v) <= 0:
                raise ValueError(f"BoxConfig: field 'boxes.size_priors.{k}' (flat key 'size_priors') must be "
                                 f"three positive (h, w, l) metres, got {v!r}")


SECTIONS: dict[str, type] = {"grounding": GroundingConfig, "camera": CameraConfig, "memory": MemoryConfig,
                             "fusion": FusionConfig, "outliers": OutlierConfig, "motion": MotionConfig,
                             "boxes": BoxConfig}
TOP_LEVEL = ("window", "prompts", "seed", "with_scale")

# The flat form's key order: that of the one flat dataclass this config grew from. Reports and
# configs written with it list keys in this order; it must not change.
FLAT_ORDER = (
    "window", "prompts", "seed",
    "object_points", "object_mask_erode", "background_points", "background_query_every", "background_margin",
    "background_exclude_boxes", "hungarian_iou", "min_tracked_points",
    "visibility_threshold", "background_max_depth", "with_scale", "camera_ransac_threshold",
    "camera_ransac_iterations", "camera_min_common", "camera_track_visibility", "camera_depth_noise",
    "camera_ransac_threshold_absolute",
    "camera_static_ground", "camera_ground_band", "camera_exclude_object_tracks", "camera_sparse_depth",
    "camera_triangle_max_edge", "camera_triangle_depth_ratio", "camera_link_rule",
    "object_ransac_threshold", "object_ransac_iterations", "object_yaw_only", "ego_relative_gate",
    "object_min_common", "moving_displacement", "yaw_smoothing_frames", "static_yaw", "resolve_static_flip",
    "static_shape_cue", "shape_cue_margin",
    "lshape_trim", "face_axis", "face_max_width", "face_max_depth_ratio", "axis_tie_cue", "creep_cue",
    "creep_min_displacement", "creep_min_consistency",
    "tau", "max_missed", "min_track_length", "gom_class_vote", "gom_merge_duplicates", "gom_relink",
    "gom_discard_incoherent", "merge_iou", "merge_min_fraction", "relink_distance", "incoherent_max_size",
    "incoherent_depth_jump",
    "fusion", "static_ego_registration", "fusion_ref_candidates", "fusion_points_per_frame", "fusion_mask_erode",
    "depth_gate", "outlier_filter", "statistical_neighbors", "statistical_std_ratio", "radius_radius",
    "radius_min_points", "dbscan_eps", "dbscan_min_points", "recovered_score_factor",
    "extent_low", "extent_high", "height_low", "height_high", "min_box_points", "size_prior_fallback",
    "complete_flat_axes", "flat_axis_fraction", "size_priors",
    "project_fused", "projected_min_visible", "projected_min_height", "projected_min_unoccluded",
    "projected_max_drift",
    "anchor_visible_faces", "completion", "ground_bottom", "ground_max_gap", "ground_radius", "ground_min_support",
    "ground_inlier", "ground_max_tilt",
    "gom_association", "camera_with_scale", "object_with_scale", "object_scale", "gom_merge_short",
)


def _flat_index() -> dict[str, tuple[str | None, str]]:
    """Flat key -> (section name, or None for a top-level field; attribute name)."""
    index: dict[str, tuple[str | None, str]] = {name: (None, name) for name in TOP_LEVEL}
    for sec, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            flat = f.metadata.get("flat", f.name)
            if flat in index:
                raise RuntimeError(f"PlotConfig: flat key '{flat}' defined twice ({index[flat]} and {sec})")
            index[flat] = (sec, f.name)
    if set(index) != set(FLAT_ORDER) or len(FLAT_ORDER) != len(index):
        raise RuntimeError(f"PlotConfig: FLAT_ORDER and the sections disagree on "
                           f"{sorted(set(index) ^ set(FLAT_ORDER))}")
    return index


FLAT_KEYS: dict[str, tuple[str | None, str]] = _flat_index()


def _plain(value: Any) -> Any:
    """A field value as plain JSON / YAML data (tuples become lists)."""
    if isinstance(value, tuple):
        return list(value)
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


@dataclass(frozen=True)
class PlotConfig:
    """Every knob of the PLOT labeler (see the module docstring). Units: metres, pixels, frames; radians."""

    window: int = 20  # appendix: 20-frame non-overlapping windows
    prompts: tuple[str, ...] = ("Car", "Pedestrian")
    seed: int = 0
    # Sim(3) instead of SE(3) for the camera's and the objects' registrations; camera.with_scale and
    # fusion.with_scale switch one of the two (camera_sim3 / object_sim3 say what each stage gets)
    with_scale: bool = False
    grounding: GroundingConfig = field(default_factory=GroundingConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    memory: MemoryConfig = field(default_factory=MemoryConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    outliers: OutlierConfig = field(default_factory=OutlierConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    boxes: BoxConfig = field(default_factory=BoxConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, "prompts", tuple(self.prompts))
        for name, cls in SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"PlotConfig: section '{name}' must be a {cls.__name__}, got "
                                 f"{type(getattr(self, name)).__name__} (flat keys go through "
                                 f"PlotConfig.from_dict or PlotConfig.replace)")
        if int(self.window) < 1:
            raise ValueError(f"PlotConfig: field 'window' = {self.window!r}: must be >= 1")

    @property
    def camera_sim3(self) -> bool:
        """The camera's registrations (Eq. 4, window links) are Sim(3): ``with_scale`` or ``camera.with_scale``."""
        return bool(self.with_scale or self.camera.with_scale)

    @property
    def object_sim3(self) -> bool:
        """The objects' registrations (Eq. 6) are Sim(3): ``with_scale`` or ``fusion.with_scale``."""
        return bool(self.with_scale or self.fusion.with_scale)

    # ------------------------------------------------------------------ (de)serialisation
    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None, source: str = "config") -> PlotConfig:
        """Build from a plain dict (e.g. parsed YAML) of flat keys and / or sections over the defaults.

        A nested ``{"plot": {...}}`` dict is accepted too (the experiment YAML's section). Unknown
        keys, a section field given under the wrong section, and one field given twice raise
        ValueError naming the key and ``source``.
        """
        return cls().updated(data, source)

    @classmethod
    def from_yaml(cls, path: str | Path) -> PlotConfig:
        """Load a YAML file (flat keys and / or sections, or all of it under a ``plot:`` key)."""
        import yaml

        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ValueError(f"{path}: not valid YAML: {exc}") from exc
        if not isinstance(data, dict):
            raise ValueError(f"{path}: expected a mapping of PLOT config keys")
        return cls.from_dict(data, source=str(path))

    def to_dict(self) -> dict[str, Any]:
        """The flat, JSON / YAML-serialisable dict (keys in ``FLAT_ORDER``; tuples become lists)."""
        out = {}
        for flat in FLAT_ORDER:
            sec, attr = FLAT_KEYS[flat]
            out[flat] = _plain(getattr(self if sec is None else getattr(self, sec), attr))
        return out

    def to_section_dict(self) -> dict[str, Any]:
        """The sectioned form (``{"window": .., "camera": {"ransac_threshold": ..}, ..}``); ``from_dict`` reads it."""
        out: dict[str, Any] = {name: _plain(getattr(self, name)) for name in TOP_LEVEL}
        for sec in SECTIONS:
            out[sec] = {f.name: _plain(getattr(getattr(self, sec), f.name))
                        for f in dataclasses.fields(getattr(self, sec))}
        return out

    def replace(self, **changes: Any) -> PlotConfig:
        """A copy with some fields changed (validated): flat keys, or a whole section object by name."""
        return self.updated(changes, source="PlotConfig.replace")

    def updated(self, data: Mapping[str, Any] | None, source: str = "config") -> PlotConfig:
        """A copy with the keys of ``data`` (flat, sectioned, or section objects) applied; see ``from_dict``."""
        data = dict(data or {})
        if set(data) == {"plot"} and isinstance(data["plot"], Mapping):
            data = dict(data["plot"])
        top, sections, whole = _route(data, source)
        try:
            new = {sec: dataclasses.replace(whole.get(sec, getattr(self, sec)), **attrs)
                   for sec, attrs in sections.items()}
            new.update({sec: obj for sec, obj in whole.items() if sec not in new})
            return dataclasses.replace(self, **top, **new)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{source}: {exc}") from exc


def _route(data: dict[str, Any], source: str):
    """Split flat / sectioned keys into (top-level changes, {section: {attr: value}}, {section: object})."""
    top: dict[str, Any] = {}
    sections: dict[str, dict[str, Any]] = {}
    whole: dict[str, Any] = {}
    given: dict[tuple[str | None, str], str] = {}  # (section, attr) -> the key it was given as
    unknown: list[str] = []

    def put(sec: str | None, attr: str, value: Any, key: str) -> None:
        if (sec, attr) in given:
            raise ValueError(f"{source}: PLOT config field '{attr if sec is None else f'{sec}.{attr}'}' given "
                             f"twice, as '{given[(sec, attr)]}' and as '{key}'")
        given[(sec, attr)] = key
        (top if sec is None else sections.setdefault(sec, {}))[attr] = value

    for key, value in data.items():
        if key in SECTIONS and isinstance(value, SECTIONS[key]):
            whole[key] = value
        elif key in SECTIONS and isinstance(value, Mapping):
            for attr, v in value.items():
                put(key, _section_attr(key, str(attr), source), v, f"{key}.{attr}")
        elif key in FLAT_KEYS:
            put(*FLAT_KEYS[key], value, key)
        elif key in SECTIONS:
            raise ValueError(f"{source}: PLOT config section '{key}' must be a mapping of "
                             f"{SECTIONS[key].__name__} fields, got {type(value).__name__}")
        else:
            unknown.append(str(key))
    if unknown:
        raise ValueError(f"{source}: unknown PLOT config key(s) {sorted(unknown)}; known keys: {sorted(FLAT_KEYS)} "
                         f"and the sections {sorted(SECTIONS)}")
    both = sorted(set(whole) & set(sections))
    if both:
        raise ValueError(f"{source}: PLOT config section '{both[0]}' given whole and field by field")
    return top, sections, whole


def _section_attr(sec: str, attr: str, source: str) -> str:
    """``attr`` if it is a field of section ``sec``, else a ValueError that says where it belongs."""
    names = {f.name for f in dataclasses.fields(SECTIONS[sec])}
    if attr in names:
        return attr
    home = FLAT_KEYS.get(attr)
    if home is not None and home[0] == sec:
        hint = f"; in the section it is called '{sec}.{home[1]}'"
    elif home is not None:
        hint = f"; it belongs {'at the top level' if home[0] is None else f'to {home[0]}.{home[1]}'}"
    else:
        hint = ""
    raise ValueError(f"{source}: '{sec}.{attr}' is not a field of the PLOT config section '{sec}' "
                     f"(its fields: {sorted(names)}){hint}")


PRESETS: dict[str, dict[str, Any]] = {
    "default": {},
    # the paper's ablation switches, one step at a time
    "no_gom": {"gom_class_vote": False, "gom_merge_duplicates": False, "gom_relink": False,
               "gom_discard_incoherent": False},
    # the paper's contrast to the GOM: frame-to-frame association through the previous frame's tracked
    # masks, no memory of lost tracks, no recovered or projected boxes, none of the memory's checks
    "naive_association": {"gom_association": "naive", "gom_class_vote": False, "gom_merge_duplicates": False,
                          "gom_relink": False, "gom_discard_incoherent": False, "project_fused": False},
    "no_fusion": {"fusion": False},
    "sim3": {"with_scale": True},
    "sim3_camera": {"camera_with_scale": True},
    "sim3_objects": {"object_with_scale": True},
    # project addition: static cars' headings from their shape where it is clear
    "shape_cue": {"static_shape_cue": True},
    # masks in a few frames only (e.g. 2D boxes of some labeled frames): the camera motion keeps off the
    # tracks that enter an object's mask and takes the ground's motion (docs/bench/real_labels.md)
    "few_masks": {"camera_exclude_object_tracks": True, "camera_static_ground": True, "camera_depth_noise": "auto"},
}


def preset(name: str) -> PlotConfig:
    """A named preset (the keys of ``PRESETS``: ``default``, ``no_gom``, ``naive_association``, ``no_fusion``,
    ``sim3``, ``sim3_camera``, ``sim3_objects``, ``shape_cue``, ``few_masks``)."""
    if name not in PRESETS:
        raise ValueError(f"unknown PLOT preset '{name}'; known: {sorted(PRESETS)}")
    return PlotConfig.from_dict(PRESETS[name], source=f"preset '{name}'")
