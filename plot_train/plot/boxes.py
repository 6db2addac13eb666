"""Box fitting: a KITTI box per object per frame from its (fused) cloud in that frame.

Convention (KITTI rectified camera; box7 = [x, y, z, h, w, l, ry], (x, y, z) bottom-face centre):
    * yaw comes from the motion stage (``motion``), never from the box fit;
    * extents are percentiles (``boxes.extent_low`` .. ``extent_high``) of the points' coordinates along
      the object axes (l along the object x, w along the object z, h along camera y);
    * the bottom sits on the cloud's lowest points (the ``extent_high`` percentile of y, y down);
    * one size per track: the median over its frames of the per-frame extents;
    * no class size priors unless the cloud has fewer than ``min_box_points`` points; then (with
      ``size_prior_fallback``) the class prior is used around the points' median, flagged
      ``size_prior`` in the sidecar. With ``complete_flat_axes``, an axis of the track size (w or l)
      under ``flat_axis_fraction`` of the class prior (the cloud is one face: a car seen straight
      from behind) takes the prior's extent and grows away from the camera, flagged
      ``size_prior_axis``.
    * the 2D box is the projection of the 3D box's 8 corners, clipped to the image
      (``geometry.boxes.box2d_from_corners``); truncation is the share of the unclipped projected
      box outside the image. alpha = ry - atan2(x, z).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from plot_train.data.kitti.objects import KittiObject
from plot_train.plot import _geom as G
from plot_train.plot.config import BoxConfig
from plot_train.plot.flags import BoxFlag


@dataclass
class FrameBox:
    """One fitted box in one frame (camera frame t)."""

    location: np.ndarray  # (3,) bottom centre, m
    dims: np.ndarray  # (3,) h, w, l, m
    ry: float
    flags: list[str] = field(default_factory=list)


def fit_extents(points: np.ndarray, ry: float, low: float, high: float, height_low: float | None = None,
                height_high: float | None = None):
    """Per-frame fit: (bottom centre (3,), size (3,) h w l) of ``points`` at yaw ry.

    Horizontal extents (l, w) use the ``low``..``high`` percentiles, the height its own
    ``height_low``..``height_high`` (default the same): fused monocular clouds are smeared along
    the viewing rays (horizontal), not vertically, so the horizontal trim must be stronger.
    """
    R = G.yaw_to_matrix(ry)
    local = points @ R  # coordinates along object x (l), camera y, object z (w)
    lo = np.percentile(local, low, axis=0)
    hi = np.percentile(local, high, axis=0)
    lo[1] = np.percentile(local[:, 1], low if height_low is None else height_low)
    hi[1] = np.percentile(local[:, 1], high if height_high is None else height_high)
    bottom_local = np.array([(lo[0] + hi[0]) / 2, hi[1], (lo[2] + hi[2]) / 2])
    size = np.array([hi[1] - lo[1], hi[2] - lo[2], hi[0] - lo[0]])  # h, w, l
    return R @ bottom_local, size


def fit_track_boxes(clouds: dict[int, np.ndarray], yaws: dict[int, float], cls: str, boxes: BoxConfig, *,
                    pad_px: float, fy: float) -> dict[int, FrameBox]:
    """Boxes for the frames of one track; ``clouds[t]`` (n,3) camera t, ``yaws[t]`` KITTI ry in camera t.

    ``pad_px``: pixels the masks were eroded by before lifting; the cloud is then that many pixels
    short of the silhouette at top and bottom, so the fitted height grows by 2 * pad_px * z / fy
    (z the cloud's median depth) and the bottom drops by pad_px * z / fy (``fy`` in pixels).
    """
    fits = {}
    sparse = []
    for t, pts in clouds.items():
        if t not in yaws:
            continue
        if len(pts) >= boxes.min_box_points:
            bottom, size = fit_extents(pts, yaws[t], boxes.extent_low, boxes.extent_high, boxes.height_low,
                                       boxes.height_high)
            if pad_px > 0:
                m = pad_px * float(np.median(pts[:, 2])) / fy
                bottom = bottom + np.array([0.0, m, 0.0])
                size = size + np.array([2 * m, 0.0, 0.0])
            fits[t] = (bottom, size)
        elif len(pts) >= 1:
            sparse.append(t)
    out: dict[int, FrameBox] = {}
    if fits:
        size = np.median(np.stack([s for _, s in fits.values()]), 0)
        size = np.maximum(size, 0.1)
        grow = np.zeros(3)  # (h, w, l) metres added to a flat axis (one face seen)
        prior = boxes.size_priors.get(cls)
        if boxes.complete_flat_axes and prior is not None:
            for a in (1, 2):  # width, length; the height is always seen whole
                if size[a] < boxes.flat_axis_fraction * prior[a]:
                    grow[a] = prior[a] - size[a]
                    size[a] = prior[a]
        for t, (bottom_fit, _) in fits.items():
            flags = []
            loc = bottom_fit.copy()
            R = G.yaw_to_matrix(yaws[t])
            for a, axis_col in ((1, 2), (2, 0)):  # w along object z (column 2), l along object x (column 0)
                if grow[a] > 0:
                    axis = R[:, axis_col]
                    away = np.sign(axis @ loc) or 1.0  # the seen face is the near one: grow away from the camera
                    loc = loc + away * axis * grow[a] / 2
                    flags.append(BoxFlag.SIZE_PRIOR_AXIS)
            out[t] = FrameBox(loc, size.copy(), float(G.wrap_angle(yaws[t])), flags)
    prior = boxes.size_priors.get(cls)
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
