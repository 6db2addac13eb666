"""Box fitting: a KITTI box per object per frame from its (fused) cloud in that frame.

Convention (KITTI rectified camera; box7 = [x, y, z, h, w, l, ry], (x, y, z) bottom-face centre):
    * yaw comes from the motion stage (``motion``), never from the box fit;
    * extents are percentiles (``boxes.extent_low`` .. ``extent_high``) of the points' coordinates along
      the object axes (l along the object x, w along the object z, h along camera y);
    * the bottom sits on the cloud's lowest points (the ``extent_high`` percentile of y, y down); with
      ``ground_bottom`` it goes down to the frame's road plane (ground.py) where the lowest points
      are above it by at most ``ground_max_gap`` (the 2D box cut the wheels), flagged ``ground``;
    * one size per track: the median over its frames of the per-frame extents;
    * no class size priors unless the cloud has fewer than ``min_box_points`` points; then (with
      ``size_prior_fallback``) the class prior is used around the points' median, flagged
      ``size_prior`` in the sidecar. With ``complete_flat_axes``, an axis of the track size (w or l)
      takes the prior's extent, flagged ``size_prior_axis``, when ``completion`` says it is
      incomplete: ``"fraction"``, under ``flat_axis_fraction`` of the prior (the cloud is one face: a
      car seen straight from behind); ``"one_sided"``, shorter than the prior while only the near
      face of that axis was ever in view (the camera outside the box's slab along it in every frame);
    * placement (``anchor_visible_faces``): per frame and per horizontal axis, the face whose outward
      normal points toward the camera centre (the camera outside the slab on that side) stays where
      its points put it and the track's extent lies behind it, away from the camera; an axis seen
      side-on (the camera inside the slab, both ends in view) stays centred on its points. Off, the
      box is centred on the frame's points and a completed axis grows by half its gain away from the
      camera (the sign of the axis along the box's position: arbitrary for an axis across the ray);
    * the 2D box is the projection of the 3D box's 8 corners, clipped to the image
      (``geometry.boxes.box2d_from_corners``); truncation is the share of the unclipped projected
      box outside the image. alpha = ry - atan2(x, z).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from plot_train.data.kitti.objects import KittiObject
from plot_train.plot import _geom as G
from plot_train.plot.config import BoxConfig
from plot_train.plot.flags import BoxFlag
from plot_train.plot.ground import GroundPlane

# (size index in h, w, l; column of the yaw matrix = object axis): w along object z, l along object x
_HORIZONTAL = ((1, 2), (2, 0))


@dataclass
class FrameBox:
    """One fitted box in one frame (camera frame t)."""

    location: np.ndarray  # (3,) bottom centre, m
    dims: np.ndarray  # (3,) h, w, l, m
    ry: float
    flags: list[str] = field(default_factory=list)


@dataclass
class _FrameFit:
    """One frame's fit: bottom centre (3,) and size (h, w, l) in camera t, the object axes R (3, 3) and
    the horizontal extents ``lo`` / ``hi`` (3,) along them (object x, camera y, object z; the camera
    centre is the origin of these coordinates)."""

    bottom: np.ndarray
    size: np.ndarray
    R: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    flags: list[str] = field(default_factory=list)

    def one_sided(self, col: int) -> bool:
        """Whether only one face across object axis ``col`` (0 = x, 2 = z) faces the camera: the camera
        centre lies outside the slab lo..hi along that axis."""
        return bool(self.lo[col] > 0 or self.hi[col] < 0)


def local_extents(points: np.ndarray, ry: float, low: float, high: float, height_low: float | None = None,
                  height_high: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(R, lo, hi): the yaw matrix of ry and the percentile extents (3,) of ``points`` (n, 3, camera
    frame, m) along (object x, camera y, object z); the camera centre is at 0 on each axis.

    Horizontal extents use the ``low``..``high`` percentiles, the height its own
    ``height_low``..``height_high`` (default the same): fused monocular clouds are smeared along
    the viewing rays (horizontal), not vertically, so the horizontal trim must be stronger.
    """
    R = G.yaw_to_matrix(ry)
    local = points @ R  # coordinates along object x (l), camera y, object z (w)
    lo = np.percentile(local, low, axis=0)
    hi = np.percentile(local, high, axis=0)
    lo[1] = np.percentile(local[:, 1], low if height_low is None else height_low)
    hi[1] = np.percentile(local[:, 1], high if height_high is None else height_high)
    return R, lo, hi


def fit_extents(points: np.ndarray, ry: float, low: float, high: float, height_low: float | None = None,
                height_high: float | None = None):
    """Per-frame fit: (bottom centre (3,), size (3,) h w l) of ``points`` at yaw ry, centred on the
    points' extents (``local_extents``)."""
    R, lo, hi = local_extents(points, ry, low, high, height_low, height_high)
    bottom_local = np.array([(lo[0] + hi[0]) / 2, hi[1], (lo[2] + hi[2]) / 2])
    size = np.array([hi[1] - lo[1], hi[2] - lo[2], hi[0] - lo[0]])  # h, w, l
    return R @ bottom_local, size


def _frame_fit(pts: np.ndarray, ry: float, boxes: BoxConfig, pad_px: float, fy: float,
               ground: GroundPlane | None) -> _FrameFit:
    """One frame's fit (``fit_track_boxes`` documents ``pad_px``, ``fy``; ``ground`` this frame's road)."""
    R, lo, hi = local_extents(pts, ry, boxes.extent_low, boxes.extent_high, boxes.height_low, boxes.height_high)
    bottom = R @ np.array([(lo[0] + hi[0]) / 2, hi[1], (lo[2] + hi[2]) / 2])
    size = np.array([hi[1] - lo[1], hi[2] - lo[2], hi[0] - lo[0]])  # h, w, l
    if pad_px > 0:
        m = pad_px * float(np.median(pts[:, 2])) / fy
        bottom = bottom + np.array([0.0, m, 0.0])
        size = size + np.array([2 * m, 0.0, 0.0])
    fit = _FrameFit(bottom, size, R, lo, hi)
    if boxes.ground_bottom and ground is not None:
        _to_ground(fit, ground, boxes)
    return fit


def _to_ground(fit: _FrameFit, ground: GroundPlane, boxes: BoxConfig) -> None:
    """Lower the fit's bottom onto ``ground`` (its top stays) where the road is seen near the box
    (``ground_min_support`` inliers within ``ground_radius``) and lies 0..``ground_max_gap`` m below."""
    x, y, z = fit.bottom
    if ground.support(x, z, boxes.ground_radius) < boxes.ground_min_support:
        return
    gap = ground.y_at(x, z) - y  # camera y points down: > 0 when the road is below the bottom
    if 0 < gap <= boxes.ground_max_gap:
        fit.bottom = fit.bottom + np.array([0.0, gap, 0.0])
        fit.size = fit.size + np.array([gap, 0.0, 0.0])
        fit.flags.append(BoxFlag.GROUND)


def _completed_size(fits: Mapping[int, _FrameFit], prior, boxes: BoxConfig) -> tuple[np.ndarray, np.ndarray]:
    """(track size (h, w, l), metres each horizontal axis gained from the class prior ``prior`` or None)."""
    size = np.maximum(np.median(np.stack([f.size for f in fits.values()]), 0), 0.1)
    grow = np.zeros(3)  # (h, w, l) metres added to an incomplete axis; the height is always seen whole
    if not boxes.complete_flat_axes or prior is None:
        return size, grow
    for a, col in _HORIZONTAL:
        if boxes.completion == "fraction":
            incomplete = size[a] < boxes.flat_axis_fraction * prior[a]
        else:  # "one_sided"
            incomplete = size[a] < prior[a] and all(f.one_sided(col) for f in fits.values())
        if incomplete:
            grow[a] = prior[a] - size[a]
            size[a] = prior[a]
    return size, grow


def _place(fit: _FrameFit, size: np.ndarray, grow: np.ndarray, boxes: BoxConfig) -> np.ndarray:
    """Bottom centre (3,) in camera t of a box of the track ``size`` in the frame of ``fit`` (module docstring)."""
    if not boxes.anchor_visible_faces:
        loc = fit.bottom.copy()
        for a, col in _HORIZONTAL:
            if grow[a] > 0:
                axis = fit.R[:, col]
                away = np.sign(axis @ loc) or 1.0  # the seen face is the near one: grow away from the camera
                loc = loc + away * axis * grow[a] / 2
        return loc
    centre = (fit.lo + fit.hi) / 2
    for a, col in _HORIZONTAL:
        if fit.lo[col] > 0:  # the low face looks at the camera
            centre[col] = fit.lo[col] + size[a] / 2
        elif fit.hi[col] < 0:
            centre[col] = fit.hi[col] - size[a] / 2
    centre[1] = (fit.R.T @ fit.bottom)[1]
    return fit.R @ centre


def fit_track_boxes(clouds: dict[int, np.ndarray], yaws: dict[int, float], cls: str, boxes: BoxConfig, *,
                    pad_px: float, fy: float, ground: Mapping[int, GroundPlane] | None) -> dict[int, FrameBox]:
    """Boxes for the frames of one track; ``clouds[t]`` (n,3) camera t, ``yaws[t]`` KITTI ry in camera t.

    ``pad_px``: pixels the masks were eroded by before lifting; the cloud is then that many pixels
    short of the silhouette at top and bottom, so the fitted height grows by 2 * pad_px * z / fy
    (z the cloud's median depth) and the bottom drops by pad_px * z / fy (``fy`` in pixels).
    ``ground``: {t: the road plane of frame t} (ground.py) for ``boxes.ground_bottom``, or None.
    """
    ground = ground or {}
    fits: dict[int, _FrameFit] = {}
    sparse = []
    for t, pts in clouds.items():
        if t not in yaws:
            continue
        if len(pts) >= boxes.min_box_points:
            fits[t] = _frame_fit(pts, yaws[t], boxes, pad_px, fy, ground.get(t))
        elif len(pts) >= 1:
            sparse.append(t)
    out: dict[int, FrameBox] = {}
    prior = boxes.size_priors.get(cls)
    if fits:
        size, grow = _completed_size(fits, prior, boxes)
        axis_flags = [BoxFlag.SIZE_PRIOR_AXIS for a, _ in _HORIZONTAL if grow[a] > 0]
        for t, fit in fits.items():
            out[t] = FrameBox(_place(fit, size, grow, boxes), size.copy(), float(G.wrap_angle(yaws[t])),
                              axis_flags + fit.flags)
    for t in sparse:
        if boxes.size_prior_fallback and prior is not None:
            pts = clouds[t]
            h, w, length = prior
            med = np.median(pts, 0)
            ry = float(G.wrap_angle(yaws[t]))
            loc = med + np.array([0.0, h / 2, 0.0])
            out[t] = FrameBox(loc, np.array([h, w, length]), ry, [BoxFlag.SIZE_PRIOR])
    return out


def to_kitti(box: FrameBox, cls: str, score: float, K: np.ndarray, width: int, height: int) -> KittiObject | None:
    """KittiObject of a fitted box in a frame of size (width, height); None when it is not in view."""
    if box.location[2] <= 0.5:
        return None
    corners = G.box_corners(box.location[None], box.dims[None], np.array([box.ry]))
    if (corners[0, :, 2] <= 0.1).all():
        return None
    bbox = G.box2d_from_corners(corners, K, width, height)[0]
    if bbox[2] - bbox[0] < 1 or bbox[3] - bbox[1] < 1:
        return None
    c = corners[0].copy()
    c[:, 2] = np.maximum(c[:, 2], 0.1)
    uv, _ = G.project(c, K)
    full = (uv[:, 0].max() - uv[:, 0].min()) * (uv[:, 1].max() - uv[:, 1].min())
    clipped = (bbox[2] - bbox[0]) * (bbox[3] - bbox[1])
    trunc = float(np.clip(1 - clipped / full, 0, 1)) if full > 0 else 0.0
    alpha = G.ry_to_alpha(box.ry, box.location[0], box.location[2])
    return KittiObject(type=cls, truncated=round(trunc, 2), occluded=0, alpha=float(alpha), bbox=bbox,
                       dims=box.dims, location=box.location, ry=float(box.ry), score=float(score))
