"""Temporal grounding (PLOT Sec. 3.1): predicted masks propagated by the point tracker.

Every predicted mask M_k^t of every frame seeds query points (sampled inside the mask, away from
its boundary); background queries are sampled outside all object masks (and a margin) every few
frames. One tracker call tracks them all over the window.

Tracked masks. A tracked mask M_k^{s<-t} is the convex hull of the query points of M_k^t that are
visible at frame s (at least ``memory.min_tracked_points``), rasterised with OpenCV. The hull, not a
dilation of the points: a few dozen points sampled inside a car cover its silhouette's hull well,
and the hull needs no kernel size tuned to the point density. IoU against predicted masks is
computed exactly, pixel for pixel, inside the union of the two boxes (cheap: crops only).

Matching (Eq. 2) is the Hungarian algorithm (scipy ``linear_sum_assignment``) on the IoU matrix;
pairs under ``memory.hungarian_iou`` (appendix: 0.4) are rejected after the assignment.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from plot_train.perception.protocols import Instances, Tracks
from plot_train.plot.config import GroundingConfig


@dataclass
class Grounding:
    """All tracks of a window and who seeded them.

    ``object_queries[(t, k)]`` are the indices (into ``tracks``' N axis) of the queries sampled in
    the k-th predicted mask of frame t; ``background`` the indices of background queries.
    """

    tracks: Tracks
    object_queries: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)
    background: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


def mask_boxes(masks: np.ndarray) -> np.ndarray:
    """(N,H,W) bool -> (N,4) integer ltrb pixel boxes (inclusive); empty masks give (0,0,-1,-1)."""
    out = np.zeros((len(masks), 4), np.int64)
    for i, m in enumerate(masks):
        rows = np.flatnonzero(m.any(1))
        cols = np.flatnonzero(m.any(0))
        out[i] = (cols[0], rows[0], cols[-1], rows[-1]) if len(rows) else (0, 0, -1, -1)
    return out


def _erode(mask: np.ndarray, px: int) -> np.ndarray:
    if px <= 0:
        return mask
    import cv2

    k = np.ones((2 * px + 1, 2 * px + 1), np.uint8)
    return cv2.erode(mask.astype(np.uint8), k).astype(bool)


def sample_in_mask(mask: np.ndarray, n: int, rng: np.random.Generator, erode: int = 0) -> np.ndarray:
    """Up to ``n`` pixel centres (x, y) float32 inside ``mask``, preferring its eroded interior."""
    inner = _erode(mask, erode)
    if inner.sum() < max(3, n // 4):
        inner = mask
    v, u = np.nonzero(inner)
    if len(u) == 0:
        return np.zeros((0, 2), np.float32)
    pick = rng.choice(len(u), size=min(n, len(u)), replace=False)
    return np.stack([u[pick], v[pick]], 1).astype(np.float32)


def sample_background(instances: Instances, n: int, margin: int, rng: np.random.Generator,
                      shape: tuple[int, int], exclude_boxes: bool = True) -> np.ndarray:
    """Up to ``n`` pixels (x, y) outside every object mask dilated by ``margin`` px.

    With ``exclude_boxes`` the instances' whole 2D boxes are left out too: a mask refined from a
    box (or a segmenter's thin mask) leaves parts of a vehicle outside it, and on real traffic
    those parts, moving with the vehicle, outnumbered the static background and dragged the
    camera motion backwards (docs/bench/real_motion.md).
    """
    h, w = shape
    union = instances.masks.any(0) if len(instances) else np.zeros((h, w), bool)
    if exclude_boxes and len(instances) and instances.boxes is not None:
        union = union.copy()
        for left, top, right, bottom in np.asarray(instances.boxes, float):
            x0, y0 = max(int(np.floor(left)), 0), max(int(np.floor(top)), 0)
            x1, y1 = min(int(np.ceil(right)) + 1, w), min(int(np.ceil(bottom)) + 1, h)
            if x1 > x0 and y1 > y0:
                union[y0:y1, x0:x1] = True
    if margin > 0 and union.any():
        import cv2

        k = np.ones((2 * margin + 1, 2 * margin + 1), np.uint8)
        union = cv2.dilate(union.astype(np.uint8), k).astype(bool)
    free = ~union
    v, u = np.nonzero(free)
    if len(u) == 0:
        return np.zeros((0, 2), np.float32)
    pick = rng.choice(len(u), size=min(n, len(u)), replace=False)
    return np.stack([u[pick], v[pick]], 1).astype(np.float32)


def build_queries(instances: Sequence[Instances], shape: tuple[int, int], grounding: GroundingConfig, *,
                  seed: int):
    """Queries (N,3) (t, x, y) for all masks and the background, plus who seeded each.

    Returns (queries, object_queries dict (t,k) -> indices, background indices).
    """
    rng = np.random.default_rng(seed)
    T = len(instances)
    chunks: list[np.ndarray] = []
    obj: dict[tuple[int, int], np.ndarray] = {}
    n = 0
    for t, inst in enumerate(instances):
        for k in range(len(inst)):
            xy = sample_in_mask(inst.masks[k], grounding.object_points, rng, grounding.object_mask_erode)
            chunks.append(np.column_stack([np.full(len(xy), t, np.float32), xy]))
            obj[(t, k)] = np.arange(n, n + len(xy))
            n += len(xy)
    bg_frames = sorted(set(range(0, T, max(1, grounding.background_query_every))))
    per = int(np.ceil(grounding.background_points / max(1, len(bg_frames))))
    bg = []
    for t in bg_frames:
        xy = sample_background(instances[t], per, grounding.background_margin, rng, shape,
                               grounding.background_exclude_boxes)
        chunks.append(np.column_stack([np.full(len(xy), t, np.float32), xy]))
        bg.append(np.arange(n, n + len(xy)))
        n += len(xy)
    queries = np.concatenate(chunks, 0).astype(np.float32) if chunks else np.zeros((0, 3), np.float32)
    background = np.concatenate(bg) if bg else np.zeros(0, np.int64)
    return queries, obj, background


def ground_window(frames, instances: Sequence[Instances], tracker, grounding: GroundingConfig, *,
                  seed: int) -> Grounding:
    """Sample queries for all predicted masks and the background and track them (one tracker call).

    ``seed`` drives the query sampling (the same seed, the same queries).
    """
    shape = (frames[0].height, frames[0].width)
    queries, obj, bg = build_queries(instances, shape, grounding, seed=seed)
    T = len(frames)
    if len(queries) == 0:
        tracks = Tracks(np.zeros((T, 0, 2), np.float32), np.zeros((T, 0), bool), queries)
    else:
        tracks = tracker.track(list(frames), queries)
        if tracks.tracks.shape[:2] != (T, len(queries)) or tracks.visibility.shape != (T, len(queries)):
            raise ValueError(
                f"tracker '{getattr(tracker, 'name', tracker)}' returned tracks {tracks.tracks.shape} / visibility "
                f"{tracks.visibility.shape}; expected ({T}, {len(queries)}, 2) / ({T}, {len(queries)})")
        vis = tracks.visibility.astype(bool) & np.isfinite(tracks.tracks).all(2)
        tracks = Tracks(tracks.tracks.astype(np.float32), vis, queries)
    return Grounding(tracks, obj, bg)


# ---------------------------------------------------------------------------------- tracked masks
def hull_mask_iou(points_xy: np.ndarray, mask: np.ndarray, mask_box: np.ndarray) -> float:
    """IoU of the convex hull of ``points_xy`` (n,2) with ``mask`` (H,W), inside the boxes' union."""
    import cv2

    if len(points_xy) < 3 or mask_box[2] < mask_box[0]:
        return 0.0
    h, w = mask.shape
    pts = np.clip(np.rint(points_xy), [0, 0], [w - 1, h - 1]).astype(np.int32)
    x0 = int(min(pts[:, 0].min(), mask_box[0]))
    y0 = int(min(pts[:, 1].min(), mask_box[1]))
    x1 = int(max(pts[:, 0].max(), mask_box[2]))
    y1 = int(max(pts[:, 1].max(), mask_box[3]))
    # no overlap of the boxes -> IoU 0 without drawing anything
    if pts[:, 0].max() < mask_box[0] or pts[:, 0].min() > mask_box[2] or \
            pts[:, 1].max() < mask_box[1] or pts[:, 1].min() > mask_box[3]:
        return 0.0
    canvas = np.zeros((y1 - y0 + 1, x1 - x0 + 1), np.uint8)
    hull = cv2.convexHull((pts - [x0, y0]).astype(np.int32))
    cv2.fillConvexPoly(canvas, hull, 1)
    a = canvas.astype(bool)
    m = mask[y0:y1 + 1, x0:x1 + 1]
    union = np.logical_or(a, m).sum()
    return float(np.logical_and(a, m).sum() / union) if union else 0.0


def hungarian(iou: np.ndarray, threshold: float) -> list[tuple[int, int]]:
    """Eq. 2: assignment maximising the summed IoU; pairs below ``threshold`` are dropped."""
    if iou.size == 0:
        return []
    from scipy.optimize import linear_sum_assignment

    rows, cols = linear_sum_assignment(-iou)
    return [(int(r), int(c)) for r, c in zip(rows, cols) if iou[r, c] >= threshold]
