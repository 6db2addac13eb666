"""Which background tracks are the static world (the M_bg of PLOT Eq. 3-4, over the whole window).

Grounding samples background queries outside the object masks *of their query frame*. Where the
detector gave masks in some frames only (2D boxes of a few labeled frames, a detector that misses
a car for a while), a query of another frame lands on a vehicle, and on a slow queue beside the ego
car those vehicle tracks can outnumber the static ones and carry the camera motion with them. The
paper's masks are the object masks M^t of every frame, and its tracker propagates each mask to
the other frames (Eq. 1, the tracked masks M^{s<-t}); so:

    ``object_tracks(grounding, instances)``: (N_bg,) bool, True for a background track that is,
    in some frame where it is visible, inside an object's region there: a predicted mask or its 2D
    box (``Instances.boxes``), or the convex hull of an object's tracked query points (the tracked
    mask, at least ``min_points`` of them visible). Such a track is an object point (or a static
    point the tracker dragged along with one once it was occluded): the camera stage leaves it out.

A static point that only passes behind a box's corner is lost with the movers; the camera stage
has hundreds of tracks and needs a few dozen (``camera.min_common``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from plot_train.perception.protocols import Instances
from plot_train.plot.grounding import Grounding


def object_tracks(grounding: Grounding, instances: Sequence[Instances], *, min_points: int = 3,
                  margin: float = 0.0) -> np.ndarray:
    """(N_bg,) bool over ``grounding.background``: tracks inside an object region in a frame where they
    are visible (module docstring). ``margin`` (px) grows the boxes. Pixels (x, y) of the image."""
    bg = np.asarray(grounding.background, np.int64)
    xy = grounding.tracks.tracks[:, bg]
    vis = grounding.tracks.visibility[:, bg]
    hit = np.zeros(len(bg), bool)
    T = vis.shape[0]
    for t in range(min(T, len(instances))):
        hit |= vis[t] & _inside_boxes(xy[t], _boxes_of(instances[t]), margin)
    obj_xy = grounding.tracks.tracks
    obj_vis = grounding.tracks.visibility
    for q in grounding.object_queries.values():
        q = np.asarray(q, np.int64)
        if len(q) < min_points:
            continue
        for t in range(T):
            seen = obj_vis[t, q]
            if seen.sum() < min_points:
                continue
            cand = vis[t] & ~hit
            if cand.any():
                hit[cand] |= _inside_hull(obj_xy[t, q[seen]], xy[t, cand])
    return hit


def _boxes_of(inst: Instances) -> np.ndarray:
    """(n, 4) ltrb boxes of a frame's instances (from the masks when the segmenter gave none)."""
    if len(inst) == 0:
        return np.zeros((0, 4))
    if inst.boxes is not None:
        return np.asarray(inst.boxes, float)
    from plot_train.plot.grounding import mask_boxes

    return mask_boxes(inst.masks).astype(float)


def _inside_boxes(xy: np.ndarray, boxes: np.ndarray, margin: float) -> np.ndarray:
    out = np.zeros(len(xy), bool)
    for left, top, right, bottom in boxes:
        out |= (xy[:, 0] >= left - margin) & (xy[:, 0] <= right + margin) & \
               (xy[:, 1] >= top - margin) & (xy[:, 1] <= bottom + margin)
    return out


def _inside_hull(hull_pts: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Which of ``xy`` (m,2) lie inside (or on) the convex hull of ``hull_pts`` (n,2); a degenerate hull
    (collinear points) contains nothing. A point is inside when it is on the inner side of every edge."""
    import cv2

    hull = cv2.convexHull(np.asarray(hull_pts, np.float32))[:, 0, :].astype(np.float64)
    if len(hull) < 3 or cv2.contourArea(hull.astype(np.float32)) <= 0:
        return np.zeros(len(xy), bool)
    edge = np.roll(hull, -1, axis=0) - hull  # (h,2)
    rel = np.asarray(xy, np.float64)[:, None, :] - hull[None]  # (m,h,2)
    cross = edge[None, :, 0] * rel[..., 1] - edge[None, :, 1] * rel[..., 0]
    return (cross >= 0).all(1) | (cross <= 0).all(1)
