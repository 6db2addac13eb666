"""The strings a label carries besides its KITTI line: motion states and box flags.

Both are ``StrEnum``s: a member *is* its string (``MotionState.MOVING == "moving"``, same hash), so
``json.dumps``, the sidecars and the label cache write exactly the strings they always wrote, and
labels read back from those files (plain strings) compare equal to the members.
"""

from __future__ import annotations

from collections.abc import Iterable
from enum import StrEnum

MASK_PREFIX = "mask:"


class MotionState(StrEnum):
    """An object's motion over its window (PLOT Eq. 5)."""

    MOVING = "moving"
    """Its world-frame displacement over the window exceeds ``motion.moving_displacement`` (2 m); yaw
    from the direction of its world trajectory."""
    STATIC = "static"
    """Everything else (and every single-frame box); yaw from the shape of its fused cloud."""

    @classmethod
    def of(cls, moving: bool) -> MotionState:
        return cls.MOVING if moving else cls.STATIC


class BoxFlag(StrEnum):
    """Why a box is less trustworthy than a plain fit, or where it came from (the sidecar's ``flags``).

    One more flag is not a member because it carries a value: ``mask:<source>``, how the frame's
    mask was made (e.g. ``mask:depth_mode`` from the boxes segmenter); see ``mask`` and ``mask_source``.
    """

    SIZE_PRIOR = "size_prior"
    """Too few points to fit (under ``boxes.min_box_points`` in every frame): the class's prior size
    around the points' median."""
    SIZE_PRIOR_AXIS = "size_prior_axis"
    """The track's cloud is incomplete along w or l (``boxes.completion``: one face seen, or under
    ``boxes.flat_axis_fraction`` of the prior): that axis took the prior's extent, the box growing
    away from the camera."""
    GROUND = "ground"
    """The box's bottom was lowered onto the frame's road plane (``boxes.ground_bottom``): the cloud's
    lowest points were above it (a 2D box that cuts the wheels); the height grew by as much."""
    FEW_POINTS = "few_points"
    """This frame's cloud has fewer than ``boxes.min_box_points`` points (the size is the track's)."""
    RECOVERED = "recovered"
    """The detector missed the object in this frame: the box comes from the track (memory and the
    fused cloud), scored ``boxes.recovered_score_factor`` x the track's score."""
    SINGLE_FRAME = "single_frame"
    """Made by the single-frame baseline (one frame, no memory, no fusion)."""
    NO_FUSION = "no_fusion"
    """Shape fusion was switched off (``fusion.enabled``): each frame's box from its own points."""
    NO_POINTS = "no_points"
    """No candidate reference frame had lifted points: the track has no fused cloud."""
    PARTIAL_REGISTRATION = "partial_registration"
    """Some frames of the track's span could not be registered to its reference frame."""
    PROJECTED = "projected"
    """The fused object placed in a frame where it has no fitted box (``boxes.project_fused``,
    :mod:`plot_train.plot.projection`): a static object moved by the camera motion, a moving one
    interpolated between two of its boxes; scored like a recovered box."""

    @staticmethod
    def uses_size_prior(flags: Iterable[str]) -> bool:
        """Whether a box's size (or one axis of it) is the class prior's rather than fitted."""
        return any(f in (BoxFlag.SIZE_PRIOR, BoxFlag.SIZE_PRIOR_AXIS) for f in flags)

    @staticmethod
    def mask(source: str) -> str:
        """The flag naming how a frame's mask was made: ``mask:<source>``."""
        return f"{MASK_PREFIX}{source}"

    @staticmethod
    def mask_source(flag: str) -> str | None:
        """``<source>`` of a ``mask:<source>`` flag; None for any other flag."""
        return flag[len(MASK_PREFIX):] if flag.startswith(MASK_PREFIX) else None
