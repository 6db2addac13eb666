"""Noise presets of the simulated foundation models (``plot_train.perception.sim``).

Each preset is three frozen dataclasses (depth, detector, tracker). ``clean`` is the ground
truth; ``default`` is calibrated to the paper's anchors (tools/calibrate_sim.py, figures in
docs/bench/synthetic.md) with monocular-like depth error; ``classic`` is the default before
issue 15 (smooth per-frame field, per-sequence scale; the demo pins it); the other presets are the rows of the paper's Tab. 6
(``tab/tab6_depth_tracker``): ``default`` plus the injected noise of that row.

Noise kinds (what each parameter means, units):
    Depth (of a GT depth d in metres, per pixel unless stated):
        base_rel       std of a smooth (low-frequency, image-space) relative error field whose
                       amplitude grows with range: rel(d) = base_rel * (0.35 + d / 30 m);
                       a fresh field every frame (single-frame models flicker)
        scale_bias     std of a per-sequence global scale error (metric-scale ambiguity)
        edge_blur      px (at 1242 width) of the blur that smears depth across discontinuities
                       (flying pixels at object boundaries); 0 = none
        range_noise    Tab. 6 "Range Noise": d *= 1 + range_noise * N(0, 1) per pixel, so the
                       error grows linearly with distance
        patch_noise    Tab. 6 "Patch Noise": an additive N(0, patch_noise) metres offset per
                       square patch of ``patch_size`` px (at 1242 width)
        temporal_jitter Tab. 6 "Temporal Jitter": d *= s_t with s_t ~ N(1, temporal_jitter) per frame
        focal_error    std of the relative focal error of the estimated intrinsics (when asked)
        frame_scale    std of a per-frame global scale error, d *= 1 + frame_scale * N(0, 1) (a
                       monocular model's scale wanders from frame to frame; drawn apart from
                       temporal_jitter, so the Tab. 6 jitter rows add to it)
        world_rel      std of a smooth relative error field anchored to the scene (plane waves of
                       8-40 m wavelength over each pixel's true 3D point, seeded per sequence),
                       amplitude growing with range as base_rel's: one surface keeps its error
                       from frame to frame, as a monocular model's does
    Detector (per visible GT instance and frame):
        p_near, range_slope  detection probability of a fully visible object
                       p(z) = clip(p_near - range_slope * max(z - 10 m, 0), p_min, p_max)
        occlusion_power p is multiplied by visible_fraction ** occlusion_power
        track_spread   per-object persistent factor U(1 - spread, 1 + spread) on p (some objects
                       are hard in every frame, as with real detectors)
        min_pixels     masks smaller than this (px at 1242 x 375) are never detected
        boundary_px    masks eroded / dilated by up to this many px (at most 8 % of the object's
                       smaller side) and shifted by up to half of it
        bleed_prob     probability that a mask bleeds: dilated by 3x boundary_px into the background
        fp_rate        mean false positives per frame (Poisson), blobs on scenery, low scores
        flip_prob      probability of a class flip (Pedestrian <-> Cyclist, Car -> Van / Truck)
        score_mean, score_std, score_range_slope  scores ~ N(score_mean - slope * z, std) clipped
                       to [0.3, 0.99] (0.3 = Grounded-SAM box threshold)
    Tracker (per query point and frame):
        pixel_sigma    i.i.d. pixel noise std (px at 1242 width)
        drift_sigma    random-walk step std per frame away from the query frame (px)
        lose_prob      probability, per occluded frame, that the track is lost for good from there on
                       (away from the query frame)
        false_visible, false_occluded  visibility flip probabilities
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace


@dataclass(frozen=True)
class DepthNoise:
    base_rel: float = 0.0
    scale_bias: float = 0.0
    edge_blur: float = 0.0
    range_noise: float = 0.0
    patch_noise: float = 0.0
    patch_size: int = 32
    temporal_jitter: float = 0.0
    focal_error: float = 0.0
    frame_scale: float = 0.0
    world_rel: float = 0.0


@dataclass(frozen=True)
class DetectorNoise:
    p_near: float = 1.0
    range_slope: float = 0.0
    p_min: float = 0.0
    p_max: float = 1.0
    occlusion_power: float = 0.0
    track_spread: float = 0.0
    min_pixels: int = 1
    boundary_px: float = 0.0
    bleed_prob: float = 0.0
    fp_rate: float = 0.0
    flip_prob: float = 0.0
    score_mean: float = 0.95
    score_std: float = 0.0
    score_range_slope: float = 0.0


@dataclass(frozen=True)
class TrackerNoise:
    pixel_sigma: float = 0.0
    drift_sigma: float = 0.0
    lose_prob: float = 0.0
    false_visible: float = 0.0
    false_occluded: float = 0.0


@dataclass(frozen=True)
class SimPreset:
    name: str
    depth: DepthNoise
    detector: DetectorNoise
    tracker: TrackerNoise

    def to_dict(self) -> dict:
        return {"name": self.name, "depth": asdict(self.depth), "detector": asdict(self.detector),
                "tracker": asdict(self.tracker)}


CLEAN = SimPreset("clean", DepthNoise(), DetectorNoise(), TrackerNoise())

# The default before issue 15, kept by name (the demo and the tests that rely on its numbers pin it).
# Calibrated with tools/calibrate_sim.py on the classic world (docs/bench/synthetic.md): depth RMSE
# 3.60 / 3.88 m on pixels with GT depth <= 80 m (tuning / held-out world; paper 3.72); detector recall
# 66 / 56 / 51 % and 65 / 55 / 49 % at 0-30 / 30-50 / 50+ m (paper 66 / 60 / 48).
CLASSIC = SimPreset(
    "classic",
    DepthNoise(base_rel=0.071, scale_bias=0.03, edge_blur=1.5, focal_error=0.03),
    DetectorNoise(p_near=0.70, range_slope=0.0025, p_min=0.05, p_max=0.97, occlusion_power=0.6,
                  track_spread=0.2, min_pixels=40, boundary_px=2.0, bleed_prob=0.05, fp_rate=0.3,
                  flip_prob=0.03, score_mean=0.8, score_std=0.1, score_range_slope=0.004),
    TrackerNoise(pixel_sigma=0.5, drift_sigma=0.12, lose_prob=0.15, false_visible=0.02, false_occluded=0.03),
)

# Monocular-like depth (issue 15): a per-frame global scale, a smooth low-frequency field anchored
# to the scene (plus a weak one fresh per frame), bleeding across object edges, relative error
# growing with range.
# Calibrated with tools/calibrate_sim.py on the dense world (docs/bench/synthetic.md, "Calibration
# of default"): on three tuning worlds (seeds 700-702, 12 windows) frame_scale 0.008 left PLOT's
# camera ATE at 0.14 / 0.12 / 0.30 m per 20-frame window (the per-frame scale error is what drags
# the registration); 0.012 puts their mean at 0.23 m (band 0.15-0.30, paper 0.204), world_rel
# 0.060 brings depth RMSE back to about the paper's 3.72 m. Held out: seeds 900, 901. Detector and
# tracker as in classic.
MONOCULAR_DEPTH = DepthNoise(base_rel=0.02, scale_bias=0.01, edge_blur=3.0, focal_error=0.03, frame_scale=0.012,
                             world_rel=0.060)
DEFAULT = replace(CLASSIC, name="default", depth=MONOCULAR_DEPTH)

TINY_TRACKER = TrackerNoise(pixel_sigma=1.5, drift_sigma=0.35, lose_prob=0.35, false_visible=0.05,
                            false_occluded=0.08)

PRESETS: dict[str, SimPreset] = {
    "clean": CLEAN,
    "default": DEFAULT,
    "classic": CLASSIC,
    # Tab. 6 rows: the default models plus the injected noise of the row
    "tiny_tracker": replace(DEFAULT, name="tiny_tracker", tracker=TINY_TRACKER),
    "range0.04_patch0.3": replace(DEFAULT, name="range0.04_patch0.3",
                                  depth=replace(DEFAULT.depth, range_noise=0.04, patch_noise=0.3)),
    "range0.08_patch0.3": replace(DEFAULT, name="range0.08_patch0.3",
                                  depth=replace(DEFAULT.depth, range_noise=0.08, patch_noise=0.3)),
    "range0.08_patch0.6": replace(DEFAULT, name="range0.08_patch0.6",
                                  depth=replace(DEFAULT.depth, range_noise=0.08, patch_noise=0.6)),
    "jitter0.02": replace(DEFAULT, name="jitter0.02", depth=replace(DEFAULT.depth, temporal_jitter=0.02)),
    "jitter0.04": replace(DEFAULT, name="jitter0.04", depth=replace(DEFAULT.depth, temporal_jitter=0.04)),
}


def get_preset(name: str) -> SimPreset:
    """The preset called ``name`` (see ``PRESETS``); unknown names raise naming the known ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown sim preset {name!r}; known: {sorted(PRESETS)}") from None
