"""Settings of the synthetic world: one validated, serialisable dataclass.

Every knob of the generator, renderer and writers lives here (no magic numbers elsewhere that
change the output), so that ``world.json`` records exactly what made a folder.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

# KITTI 2011_09_26 P2 (calib_cam_to_cam.txt): focal and principal point at 1242 x 375.
KITTI_WIDTH = 1242
KITTI_HEIGHT = 375
KITTI_FOCAL = 721.5377
KITTI_CX = 609.5593
KITTI_CY = 172.854

# KITTI-like size distributions (h, w, l) in metres: mean and standard deviation (issue 4, sec. 1).
SIZE_STATS = {
    "Car": ((1.53, 1.63, 3.88), (0.14, 0.10, 0.43)),
    "Pedestrian": ((1.76, 0.66, 0.84), (0.11, 0.14, 0.23)),
    "Cyclist": ((1.74, 0.60, 1.76), (0.09, 0.12, 0.18)),
}

SCENES = ("classic", "dense")

# Occlusion level from the visible fraction f of an object (visible px / px it would cover alone):
# scene -> ((t0, t1), min_visible). "classic" keeps the rule its worlds were labeled with. "dense"
# follows KITTI's annotators: on KITTI tracking 0000-0010 replayed in this world (80 frames each,
# labeled Car / Van rows the replay sees occluded, f < 0.97: the replay lacks the unlabeled
# occluders), the equal-error points between consecutive KITTI levels are f = 0.91 (0 | 1) and
# f = 0.66 (1 | 2); 10 % of KITTI's level-2 cars show f < 0.29, so below 0.1 an annotator would
# not have drawn a box: DontCare (docs/bench/synthetic.md, "Occlusion levels").
OCCLUSION_RULES = {"classic": ((0.8, 0.4), 0.0), "dense": ((0.9, 0.65), 0.1)}


@dataclass
class WorldConfig:
    """What one synthetic sequence looks like.

    Units: metres, seconds, pixels. ``width`` x ``height`` is the image size; the intrinsics are
    KITTI's scaled to it (fx, cx by width / 1242; fy, cy by height / 375).
    """

    width: int = KITTI_WIDTH
    height: int = KITTI_HEIGHT
    frames: int = 60
    fps: float = 10.0
    n_objects: int = 14  # objects per sequence (parked + moving cars, pedestrians, cyclists)
    camera_height: float = 1.65  # metres above the road (KITTI)
    max_speed: float = 15.0  # ego speed cap, m/s
    stop_probability: float = 0.3  # chance that the ego speed profile contains a stop
    straight_probability: float = 0.35  # chance that the road has no curve at all
    # Label policy (stated in docs/bench/synthetic.md):
    dontcare_max_depth: float = 70.0  # farther objects are written as DontCare
    dontcare_min_height: float = 15.0  # px at 375 rows (scaled with height): smaller -> DontCare
    # visible fraction f >= t0 -> level 0, >= t1 -> 1, else 2; None: the scene's rule (OCCLUSION_RULES)
    occlusion_thresholds: tuple[float, float] | None = None
    dontcare_min_visible: float | None = None  # f below this -> DontCare; None: the scene's rule
    keyframe_stride: int = 10  # object-layout keyframes every this many frames
    keyframe_margin: int = 10  # neighbours required on each side of a keyframe (21-frame windows)
    val_fraction: float = 0.25  # share of sequences that go to ImageSets/val.txt
    threads: int = 0  # Open3D ray-casting threads (0 = automatic); output does not depend on it
    # "classic": n_objects agents drawn one by one anywhere along the road (the bench and demo
    # before issue 15); "dense": KITTI-like traffic (synthetic/dense.py), n_objects unused
    scene: str = "classic"
    density: float = 1.0  # dense scene: multiplies every count (parked rows, pedestrians, ...)

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 16:
            raise ValueError(f"WorldConfig: resolution {self.width}x{self.height} is too small (>= 16 px)")
        if self.frames < 1:
            raise ValueError(f"WorldConfig.frames must be >= 1 (got {self.frames})")
        if self.n_objects < 0:
            raise ValueError(f"WorldConfig.n_objects must be >= 0 (got {self.n_objects})")
        if not 0 < self.max_speed <= 40:
            raise ValueError(f"WorldConfig.max_speed must be in (0, 40] m/s (got {self.max_speed})")
        if self.scene not in SCENES:
            raise ValueError(f"WorldConfig.scene must be one of {SCENES} (got {self.scene!r})")
        if not 0 < self.density <= 5:
            raise ValueError(f"WorldConfig.density must be in (0, 5] (got {self.density})")
        rule = OCCLUSION_RULES[self.scene]
        if self.occlusion_thresholds is None:
            self.occlusion_thresholds = rule[0]
        if self.dontcare_min_visible is None:
            self.dontcare_min_visible = rule[1]
        self.occlusion_thresholds = tuple(float(t) for t in self.occlusion_thresholds)
        t0, t1 = self.occlusion_thresholds
        if not 0 <= self.dontcare_min_visible <= t1 <= t0 <= 1:
            raise ValueError("WorldConfig: need 0 <= dontcare_min_visible <= occlusion_thresholds[1] <= "
                             f"occlusion_thresholds[0] <= 1 (got {self.dontcare_min_visible}, {self.occlusion_thresholds})")
        self.dontcare_min_visible = float(self.dontcare_min_visible)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsics of the rendered camera at (width, height), pixels."""
        sx, sy = self.width / KITTI_WIDTH, self.height / KITTI_HEIGHT
        return np.array(
            [[KITTI_FOCAL * sx, 0.0, KITTI_CX * sx], [0.0, KITTI_FOCAL * sy, KITTI_CY * sy], [0.0, 0.0, 1.0]]
        )

    def to_dict(self) -> dict:
        d = asdict(self)
        d["occlusion_thresholds"] = list(self.occlusion_thresholds)
        return d

    @staticmethod
    def from_dict(d: dict) -> WorldConfig:
        known = {f.name for f in fields(WorldConfig)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"WorldConfig: unknown fields {sorted(unknown)}")
        return WorldConfig(**d)
