"""PLOT's hyper-parameters in one validated, serialisable dataclass.

Defaults follow the paper's appendix "Hyperparameters for Pseudo-labeling" (PLOT.tex, ~l. 658):
20-frame windows, track visibility 0.6 for camera motion, background depth <= 50 m, Hungarian
IoU 0.4, an entry unmatched for 4 frames has left, tracklets under 5 frames dropped, moving when
the world displacement exceeds 2 m, SE(3) by default with Sim(3) as an option. Everything else
(sample counts, RANSAC thresholds, the outlier filter) is ours and documented field by field.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

OUTLIER_FILTERS = ("statistical", "radius", "dbscan", "none")


@dataclass
class PlotConfig:
    """Every knob of the PLOT labeler. Units: metres, pixels, frames; angles in radians."""

    # --- windows (appendix: 20-frame non-overlapping windows) ---
    window: int = 20
    prompts: tuple[str, ...] = ("Car", "Pedestrian")
    seed: int = 0

    # --- temporal grounding (Sec. 3.1) ---
    object_points: int = 48  # query points sampled inside each predicted mask, per frame
    object_mask_erode: int = 1  # px; query points avoid the mask boundary (depth bleeding)
    background_points: int = 600  # background queries in total over the window
    background_query_every: int = 5  # background queries are sampled every N frames (and at frame 0)
    background_margin: int = 8  # px; background queries keep this far from any object mask
    background_exclude_boxes: bool = True  # and out of every instance's whole 2D box (real traffic)
    hungarian_iou: float = 0.4  # appendix: IoU threshold tracked vs predicted mask
    min_tracked_points: int = 3  # visible tracked points needed to draw a tracked mask (convex hull)

    # --- camera motion (Sec. 3.2, Eq. 4) ---
    visibility_threshold: float = 0.6  # min fraction of the window a background track is visible in
    background_max_depth: float = 50.0  # m; background points deeper than this are left out
    with_scale: bool = False  # Sim(3) instead of SE(3)
    camera_ransac_threshold: float = 0.3  # m
    camera_ransac_iterations: int = 200
    camera_min_common: int = 30  # tracks shared with the reference frame to register directly

    # --- object motion (Eq. 5-7) ---
    object_ransac_threshold: float = 0.25  # m
    object_ransac_iterations: int = 60
    object_yaw_only: bool = True  # object registrations keep yaw + translation only (ground motion)
    ego_relative_gate: float = 0.05  # static check: points fit the ego-motion within 5 % of their depth
    object_min_common: int = 6  # tracked object points shared by two frames to register them
    moving_displacement: float = 2.0  # m; appendix: moving when displacement exceeds this
    yaw_smoothing_frames: int = 3  # half-width of the local fit of the world trajectory direction
    static_yaw: str = "auto"  # "pca" (paper), "lshape" (BEV rectangle fit), "auto": lshape on crisp clouds else pca
    resolve_static_flip: bool = True  # static yaw's 180 deg ambiguity: align with traffic / ego travel
    # Project addition, off by default (checked on the synthetic world only, docs/bench/plot.md): a
    # static car's heading from its shape (motion.car_rear_score) where the score passes the margin,
    # the traffic / ego rule above elsewhere.
    static_shape_cue: bool = False
    shape_cue_margin: float = 1.0  # |car_rear_score| needed to decide by shape

    # --- Global Object Memory (Sec. 3.3) ---
    tau: float = 0.5  # a detection opens a new entry only with score > tau
    max_missed: int = 4  # appendix: unmatched for 4 consecutive frames -> left
    min_track_length: int = 5  # appendix: tracklets shorter than 5 frames are dropped
    gom_class_vote: bool = True
    gom_merge_duplicates: bool = True
    gom_relink: bool = True
    gom_discard_incoherent: bool = True
    merge_iou: float = 0.5  # tracked-mask IoU of two entries at a shared frame to call them one
    merge_min_fraction: float = 0.5  # ... at this fraction of their shared frames
    relink_distance: float = 2.0  # m; a left entry revives if a detection's 3D centre is this close
    incoherent_max_size: float = 12.0  # m; a fused cloud larger than this is not one object
    incoherent_depth_jump: float = 0.35  # relative depth jump of an entry's centre between matched frames

    # --- shape fusion (Sec. 3.4, Eq. 8) ---
    fusion: bool = True
    static_ego_registration: bool = True  # frames where the object's points fit the ego-motion use it
    fusion_ref_candidates: int = 3  # frames spread over the track tried as its reference (plus the frame
    # with the most points); the one with the least total registration error wins (Eq. 8)
    fusion_points_per_frame: int = 400  # cap of lifted mask points per frame
    fusion_mask_erode: int = 1  # px, so depth edges do not bleed into the cloud
    depth_gate: float = 4.0  # m (+10 % of the depth): mask pixels this far from the mask's median depth
    # are background seen through the mask's edge, not the object
    outlier_filter: str = "statistical"  # one of OUTLIER_FILTERS
    statistical_neighbors: int = 20
    statistical_std_ratio: float = 2.0
    radius_radius: float = 0.5  # m
    radius_min_points: int = 5
    dbscan_eps: float = 0.6  # m
    dbscan_min_points: int = 5
    recovered_score_factor: float = 0.8  # score of a box in a frame where the detector missed it

    # --- box fitting ---
    extent_low: float = 5.0  # percentile, horizontal extents (l, w): fused monocular clouds smear along rays
    extent_high: float = 95.0  # percentile
    height_low: float = 1.0  # percentile, height (top)
    height_high: float = 99.0  # percentile, height (bottom = the cloud's lowest points)
    min_box_points: int = 10  # fewer points -> prior fallback (flagged) or no box
    size_prior_fallback: bool = True
    complete_flat_axes: bool = True  # an axis seen under this fraction of the prior (one face only) takes
    flat_axis_fraction: float = 0.6  # the prior's extent, the box growing away from the camera (flagged)
    size_priors: dict[str, tuple[float, float, float]] = field(
        default_factory=lambda: {"Car": (1.52, 1.63, 3.88), "Pedestrian": (1.76, 0.66, 0.84),
                                 "Cyclist": (1.74, 0.60, 1.76)}
    )  # (h, w, l) m, KITTI class means; used only for too-sparse clouds

    def __post_init__(self) -> None:
        self.prompts = tuple(self.prompts)
        self.size_priors = {str(k): tuple(float(x) for x in v) for k, v in dict(self.size_priors).items()}
        self.validate()

    def validate(self, source: str = "PlotConfig") -> None:
        """Raise ValueError naming the field for an out-of-range value."""

        def bad(name: str, why: str) -> None:
            raise ValueError(f"{source}: field '{name}' = {getattr(self, name)!r}: {why}")

        for name in ("window", "object_points", "max_missed", "min_track_length", "fusion_ref_candidates",
                     "camera_ransac_iterations", "object_ransac_iterations", "background_query_every"):
            if int(getattr(self, name)) < 1:
                bad(name, "must be >= 1")
        for name in ("hungarian_iou", "visibility_threshold", "tau", "merge_iou", "merge_min_fraction"):
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                bad(name, "must lie in [0, 1]")
        for name in ("background_max_depth", "camera_ransac_threshold", "object_ransac_threshold",
                     "moving_displacement", "dbscan_eps", "radius_radius"):
            if float(getattr(self, name)) <= 0:
                bad(name, "must be > 0")
        if float(self.shape_cue_margin) < 0:
            bad("shape_cue_margin", "must be >= 0")
        if self.static_yaw not in ("pca", "lshape", "auto"):
            bad("static_yaw", "must be 'pca', 'lshape' or 'auto'")
        if self.outlier_filter not in OUTLIER_FILTERS:
            bad("outlier_filter", f"must be one of {OUTLIER_FILTERS}")
        if not 0 <= self.extent_low < self.extent_high <= 100:
            bad("extent_low", "need 0 <= extent_low < extent_high <= 100")
        if not 0 <= self.height_low < self.height_high <= 100:
            bad("height_low", "need 0 <= height_low < height_high <= 100")
        for k, v in self.size_priors.items():
            if len(v) != 3 or min(v) <= 0:
                raise ValueError(f"{source}: field 'size_priors.{k}' must be three positive (h, w, l) metres")

    # ------------------------------------------------------------------ (de)serialisation
    @classmethod
    def from_dict(cls, data: dict[str, Any] | None, source: str = "config") -> PlotConfig:
        """Build from a plain dict (e.g. parsed YAML); unknown keys raise ValueError naming them.

        A nested ``{"plot": {...}}`` dict is accepted too (the experiment YAML's section).
        """
        data = dict(data or {})
        if set(data) == {"plot"} and isinstance(data["plot"], dict):
            data = dict(data["plot"])
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{source}: unknown PLOT config key(s) {unknown}; known keys: {sorted(known)}")
        try:
            cfg = cls(**data)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{source}: {exc}") from exc
        return cfg

    @classmethod
    def from_yaml(cls, path: str | Path) -> PlotConfig:
        """Load a YAML file (flat keys, or a ``plot:`` section)."""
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
        """Plain, JSON/YAML-serialisable dict (tuples become lists)."""
        out = dataclasses.asdict(self)
        out["prompts"] = list(self.prompts)
        out["size_priors"] = {k: list(v) for k, v in self.size_priors.items()}
        return out

    def replace(self, **changes: Any) -> PlotConfig:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)


PRESETS: dict[str, dict[str, Any]] = {
    "default": {},
    # the paper's ablation switches, one step at a time
    "no_gom": {"gom_class_vote": False, "gom_merge_duplicates": False, "gom_relink": False,
               "gom_discard_incoherent": False},
    "no_fusion": {"fusion": False},
    "sim3": {"with_scale": True},
    # project addition: static cars' headings from their shape where it is clear
    "shape_cue": {"static_shape_cue": True},
}


def preset(name: str) -> PlotConfig:
    """A named preset (``default``, ``no_gom``, ``no_fusion``, ``sim3``, ``shape_cue``)."""
    if name not in PRESETS:
        raise ValueError(f"unknown PLOT preset '{name}'; known: {sorted(PRESETS)}")
    return PlotConfig.from_dict(PRESETS[name], source=f"preset '{name}'")
