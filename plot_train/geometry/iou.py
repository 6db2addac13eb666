"""Overlaps of boxes: 2D image boxes, rotated bird's-eye-view rectangles and KITTI 3D boxes.

Everything follows the KITTI object devkit (``evaluate_object.cpp``: ``imageBoxOverlap``,
``toPolygon``, ``groundBoxOverlap``, ``box3DOverlap``) so that :mod:`plot_train.eval.kitti_ap`
reproduces its numbers:

* 2D: intersection width/height without the "+1" pixel convention; an empty intersection
  (w <= 0 or h <= 0) is overlap 0.
* BEV: the rectangle of a box in the ground plane (x, z), side ``l`` along the object's x axis,
  side ``w`` along its z axis, turned by ``ry`` with the devkit's matrix
  ``[[cos ry, sin ry], [-sin ry, cos ry]]`` applied to the local corner (l/2, w/2): this is the
  rotation about camera +y restricted to (x, z).
* 3D: BEV intersection area times the vertical overlap. KITTI's ``location`` is the bottom centre
  and y points down, so a box spans y in [y - h, y].
* ``mode="iou"`` divides by the union (devkit criterion -1); ``mode="a"`` by the area/volume of
  the first argument (criterion 0, used for detections against DontCare regions), ``mode="b"``
  by the second (criterion 1).

The rectangle intersection is exact: the intersection of two convex quadrilaterals is the convex
hull of the corners of each inside the other and of the 16 edge-edge crossings. All candidate
points of all pairs are computed at once (no Python loop over pairs), sorted by angle about
their mean and summed with the shoelace formula; absent candidates are replaced by the first
sorted point, which adds zero-area terms only.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-9
_MODES = ("iou", "a", "b")
# Pairs handled per vectorised block in the all-pairs functions (bounds memory at ~50 MB).
_BLOCK = 65536


def _check(name: str, arr, last: int) -> np.ndarray:
    a = np.asarray(arr, dtype=np.float64)
    if a.ndim == 1 and a.size == 0:
        a = a.reshape(0, last)
    if a.ndim != 2 or a.shape[1] != last:
        raise ValueError(f"{name}: expected shape (N, {last}), got {a.shape}")
    return a


def _check_mode(mode: str) -> None:
    if mode not in _MODES:
        raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")


# ----------------------------------------------------------------------------------------- 2D
def iou_2d(a, b, mode: str = "iou") -> np.ndarray:
    """Overlap of every 2D box of ``a`` with every box of ``b``.

    Convention:
        boxes are (left, top, right, bottom) in pixels, image x right, y down; area is
        (right - left) * (bottom - top) with no "+1" (KITTI devkit ``imageBoxOverlap``).

    Args:
        a: (N, 4) boxes. b: (M, 4) boxes.
        mode: "iou" (intersection / union), "a" (intersection / area of a), "b" (/ area of b).
    Returns:
        (N, M) float64; 0 where the intersection is empty.
    """
    _check_mode(mode)
    a = _check("a", a, 4)
    b = _check("b", b, 4)
    iw = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    ih = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    valid = (iw > 0) & (ih > 0)
    inter = np.where(valid, iw * ih, 0.0)
    area_a = ((a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]))[:, None]
    area_b = ((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]))[None, :]
    if mode == "iou":
        denom = area_a + area_b - inter
    elif mode == "a":
        denom = np.broadcast_to(area_a, inter.shape)
    else:
        denom = np.broadcast_to(area_b, inter.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(valid, inter / np.where(valid, denom, 1.0), 0.0)
    return out


# ---------------------------------------------------------------------------------------- BEV
def bev_rectangles(box7) -> np.ndarray:
    """Ground-plane corners of KITTI boxes, in the devkit's order.

    Convention:
        box7 rows are [x, y, z, h, w, l, ry] (KITTI rectified camera frame, metres, location
        = bottom centre, ry about +y). Output corners are (x, z) in metres, in the order of the
        devkit's ``toPolygon``: local (l/2, w/2), (l/2, -w/2), (-l/2, -w/2), (-l/2, w/2), each
        mapped by x = cx + cos(ry) u + sin(ry) v, z = cz - sin(ry) u + cos(ry) v.

    Returns:
        (N, 4, 2) float64.
    """
    b = _check("box7", box7, 7)
    hl, hw = b[:, 5] / 2.0, b[:, 4] / 2.0
    u = np.stack([hl, hl, -hl, -hl], axis=1)
    v = np.stack([hw, -hw, -hw, hw], axis=1)
    c, s = np.cos(b[:, 6])[:, None], np.sin(b[:, 6])[:, None]
    x = b[:, 0:1] + c * u + s * v
    z = b[:, 2:3] - s * u + c * v
    return np.stack([x, z], axis=-1)


def _inside(points: np.ndarray, quad: np.ndarray) -> np.ndarray:
    """points (P, K, 2) inside-or-on convex quads (P, 4, 2) of either winding -> (P, K) bool."""
    edge = np.roll(quad, -1, axis=1) - quad  # (P, 4, 2)
    rel = points[:, :, None, :] - quad[:, None, :, :]  # (P, K, 4, 2)
    cross = edge[:, None, :, 0] * rel[..., 1] - edge[:, None, :, 1] * rel[..., 0]  # (P, K, 4)
    # Scale-aware tolerance: points on an edge count as inside (identical boxes, touching sides).
    tol = _EPS * (1.0 + np.abs(edge).sum(-1).max(-1))[:, None, None] ** 2
    return np.all(cross >= -tol, axis=2) | np.all(cross <= tol, axis=2)


def quad_intersection_area(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Exact intersection area of paired convex quadrilaterals.

    Args:
        qa, qb: (P, 4, 2) corners in order around each quad (either winding), any planar units.
    Returns:
        (P,) areas in those units squared.
    """
    p = qa.shape[0]
    if p == 0:
        return np.zeros(0)
    # Edge-edge crossings: edge i of a (a_i -> a_i+1) with edge j of b, solved in closed form.
    a0, b0 = qa[:, :, None, :], qb[:, None, :, :]
    da = (np.roll(qa, -1, axis=1) - qa)[:, :, None, :]
    db = (np.roll(qb, -1, axis=1) - qb)[:, None, :, :]
    denom = da[..., 0] * db[..., 1] - da[..., 1] * db[..., 0]  # (P, 4, 4)
    w = b0 - a0
    par = np.abs(denom) < 1e-12
    safe = np.where(par, 1.0, denom)
    t = (w[..., 0] * db[..., 1] - w[..., 1] * db[..., 0]) / safe
    s = (w[..., 0] * da[..., 1] - w[..., 1] * da[..., 0]) / safe
    ok_x = ~par & (t >= 0) & (t <= 1) & (s >= 0) & (s <= 1)
    cross_pts = (a0 + t[..., None] * da).reshape(p, 16, 2)
    pts = np.concatenate([qa, qb, cross_pts], axis=1)  # (P, 24, 2)
    valid = np.concatenate([_inside(qa, qb), _inside(qb, qa), ok_x.reshape(p, 16)], axis=1)
    n = valid.sum(1)
    has = n >= 3
    cen = (pts * valid[..., None]).sum(1) / np.maximum(n, 1)[:, None]
    ang = np.arctan2(pts[..., 1] - cen[:, None, 1], pts[..., 0] - cen[:, None, 0])
    ang = np.where(valid, ang, np.inf)
    order = np.argsort(ang, axis=1, kind="stable")
    sp = np.take_along_axis(pts, order[..., None], axis=1)
    sv = np.take_along_axis(valid, order, axis=1)
    sp = np.where(sv[..., None], sp, sp[:, :1, :])  # absent -> first point: zero-area terms
    nxt = np.roll(sp, -1, axis=1)
    area2 = (sp[..., 0] * nxt[..., 1] - sp[..., 1] * nxt[..., 0]).sum(1)
    return np.where(has, np.abs(area2) / 2.0, 0.0)


def _pair_bev_inter(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """BEV intersection areas (m^2) of paired box7 rows a[k], b[k] -> (P,)."""
    out = np.zeros(a.shape[0])
    # Skip pairs whose circumscribed circles are apart: their overlap is exactly 0.
    ra = 0.5 * np.hypot(a[:, 4], a[:, 5])
    rb = 0.5 * np.hypot(b[:, 4], b[:, 5])
    near = np.hypot(a[:, 0] - b[:, 0], a[:, 2] - b[:, 2]) <= ra + rb + 1e-9
    idx = np.nonzero(near)[0]
    for start in range(0, idx.size, _BLOCK):
        k = idx[start:start + _BLOCK]
        out[k] = quad_intersection_area(bev_rectangles(a[k]), bev_rectangles(b[k]))
    return out


def _pair_overlap(a: np.ndarray, b: np.ndarray, mode: str, three_d: bool) -> np.ndarray:
    inter = _pair_bev_inter(a, b)
    if three_d:
        # y down, bottom at y: box spans [y - h, y] (devkit box3DOverlap).
        ymax = np.minimum(a[:, 1], b[:, 1])
        ymin = np.maximum(a[:, 1] - a[:, 3], b[:, 1] - b[:, 3])
        inter = inter * np.maximum(0.0, ymax - ymin)
        size_a = a[:, 3] * a[:, 4] * a[:, 5]
        size_b = b[:, 3] * b[:, 4] * b[:, 5]
    else:
        size_a = a[:, 4] * a[:, 5]
        size_b = b[:, 4] * b[:, 5]
    denom = {"iou": size_a + size_b - inter, "a": size_a, "b": size_b}[mode]
    with np.errstate(divide="ignore", invalid="ignore"):
        # the clipped polygon of two identical boxes can exceed the box area by ~1e-12: keep [0, 1]
        return np.clip(np.where(inter > 0, inter / np.where(inter > 0, denom, 1.0), 0.0), 0.0, 1.0)


def pairwise_overlap(a, b, metric: str, mode: str = "iou") -> np.ndarray:
    """Overlap of paired rows a[k] with b[k] (same length P) -> (P,).

    ``metric`` is "bev" or "3d" (box7 rows) or "bbox" ((left, top, right, bottom) rows); see
    :func:`iou_bev`, :func:`iou_3d`, :func:`iou_2d` for conventions. Used by the evaluator to
    compute only the detection / ground-truth pairs of the same frame.
    """
    _check_mode(mode)
    if metric == "bbox":
        a, b = _check("a", a, 4), _check("b", b, 4)
        if a.shape != b.shape:
            raise ValueError(f"paired boxes differ in shape: {a.shape} vs {b.shape}")
        iw = np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0])
        ih = np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1])
        valid = (iw > 0) & (ih > 0)
        inter = np.where(valid, iw * ih, 0.0)
        sa = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
        sb = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
        denom = {"iou": sa + sb - inter, "a": sa, "b": sb}[mode]
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(valid, inter / np.where(valid, denom, 1.0), 0.0)
    if metric not in ("bev", "3d"):
        raise ValueError(f"metric must be 'bbox', 'bev' or '3d', got {metric!r}")
    a, b = _check("a", a, 7), _check("b", b, 7)
    if a.shape != b.shape:
        raise ValueError(f"paired boxes differ in shape: {a.shape} vs {b.shape}")
    return _pair_overlap(a, b, mode, metric == "3d")


def _all_pairs(a, b, mode: str, three_d: bool) -> np.ndarray:
    _check_mode(mode)
    a = _check("a", a, 7)
    b = _check("b", b, 7)
    n, m = a.shape[0], b.shape[0]
    ia, ib = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    vals = _pair_overlap(a[ia.ravel()], b[ib.ravel()], mode, three_d)
    return vals.reshape(n, m)


def iou_bev(a, b, mode: str = "iou") -> np.ndarray:
    """Bird's-eye-view overlap of every box7 of ``a`` with every box7 of ``b``.

    Convention:
        box7 = [x, y, z, h, w, l, ry], KITTI rectified camera frame (x right, y down, z forward),
        metres, location = bottom centre, ry = yaw about +y in radians. The BEV rectangle lies in
        the (x, z) plane with side l along the object's x axis (see :func:`bev_rectangles`);
        y and h are not used. Same as the devkit's ``groundBoxOverlap``.

    Args:
        a: (N, 7). b: (M, 7).
        mode: "iou" (/ union area), "a" (/ area of a), "b" (/ area of b).
    Returns:
        (N, M) float64 in [0, 1].
    """
    return _all_pairs(a, b, mode, three_d=False)


def iou_3d(a, b, mode: str = "iou") -> np.ndarray:
    """3D overlap of every box7 of ``a`` with every box7 of ``b``.

    Convention:
        box7 as in :func:`iou_bev`. The intersection volume is the BEV intersection area times
        the overlap of the vertical extents [y - h, y] (y down, location at the bottom face);
        union = vol_a + vol_b - intersection (devkit ``box3DOverlap``).

    Args:
        a: (N, 7). b: (M, 7).
        mode: "iou" (/ union volume), "a" (/ volume of a), "b" (/ volume of b).
    Returns:
        (N, M) float64 in [0, 1].
    """
    return _all_pairs(a, b, mode, three_d=True)


# -------------------------------------------------------------------------------------- torch
def iou_2d_torch(a, b):
    """Torch twin of :func:`iou_2d` (mode "iou"): (N, 4), (M, 4) ltrb pixels -> (N, M).

    Differentiable where the intersection is not empty; same dtype/device as ``a``.
    """
    import torch

    iw = torch.minimum(a[:, None, 2], b[None, :, 2]) - torch.maximum(a[:, None, 0], b[None, :, 0])
    ih = torch.minimum(a[:, None, 3], b[None, :, 3]) - torch.maximum(a[:, None, 1], b[None, :, 1])
    inter = iw.clamp(min=0) * ih.clamp(min=0)
    area_a = ((a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]))[:, None]
    area_b = ((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]))[None, :]
    union = area_a + area_b - inter
    return torch.where(inter > 0, inter / union.clamp(min=1e-12), torch.zeros_like(inter))


def _bev_rect_torch(b):
    import torch

    hl, hw = b[:, 5] / 2, b[:, 4] / 2
    u = torch.stack([hl, hl, -hl, -hl], dim=1)
    v = torch.stack([hw, -hw, -hw, hw], dim=1)
    c, s = torch.cos(b[:, 6])[:, None], torch.sin(b[:, 6])[:, None]
    return torch.stack([b[:, 0:1] + c * u + s * v, b[:, 2:3] - s * u + c * v], dim=-1)


def _inside_torch(points, quad):
    import torch

    edge = torch.roll(quad, -1, dims=1) - quad
    rel = points[:, :, None, :] - quad[:, None, :, :]
    cross = edge[:, None, :, 0] * rel[..., 1] - edge[:, None, :, 1] * rel[..., 0]
    tol = _EPS * (1.0 + edge.abs().sum(-1).amax(-1))[:, None, None] ** 2
    return torch.all(cross >= -tol, dim=2) | torch.all(cross <= tol, dim=2)


def _quad_inter_torch(qa, qb):
    """Torch twin of :func:`quad_intersection_area`: (P, 4, 2) x 2 -> (P,)."""
    import torch

    p = qa.shape[0]
    a0, b0 = qa[:, :, None, :], qb[:, None, :, :]
    da = (torch.roll(qa, -1, dims=1) - qa)[:, :, None, :]
    db = (torch.roll(qb, -1, dims=1) - qb)[:, None, :, :]
    denom = da[..., 0] * db[..., 1] - da[..., 1] * db[..., 0]
    w = b0 - a0
    par = denom.abs() < 1e-12
    safe = torch.where(par, torch.ones_like(denom), denom)
    t = (w[..., 0] * db[..., 1] - w[..., 1] * db[..., 0]) / safe
    s = (w[..., 0] * da[..., 1] - w[..., 1] * da[..., 0]) / safe
    ok_x = ~par & (t >= 0) & (t <= 1) & (s >= 0) & (s <= 1)
    cross_pts = (a0 + t[..., None] * da).reshape(p, 16, 2)
    pts = torch.cat([qa, qb, cross_pts], dim=1)
    valid = torch.cat([_inside_torch(qa, qb), _inside_torch(qb, qa), ok_x.reshape(p, 16)], dim=1)
    n = valid.sum(1)
    vf = valid.to(pts.dtype)
    cen = (pts * vf[..., None]).sum(1) / n.clamp(min=1)[:, None].to(pts.dtype)
    ang = torch.atan2(pts[..., 1] - cen[:, None, 1], pts[..., 0] - cen[:, None, 0]).detach()
    ang = torch.where(valid, ang, torch.full_like(ang, float("inf")))
    order = torch.argsort(ang, dim=1, stable=True)
    sp = torch.gather(pts, 1, order[..., None].expand(-1, -1, 2))
    sv = torch.gather(valid, 1, order)
    sp = torch.where(sv[..., None], sp, sp[:, :1, :].expand_as(sp))
    nxt = torch.roll(sp, -1, dims=1)
    area2 = (sp[..., 0] * nxt[..., 1] - sp[..., 1] * nxt[..., 0]).sum(1)
    return torch.where(n >= 3, area2.abs() / 2, torch.zeros_like(area2))


def _overlap_torch(a, b, three_d: bool):
    import torch

    n, m = a.shape[0], b.shape[0]
    if n == 0 or m == 0:
        return a.new_zeros((n, m))
    ia = torch.arange(n, device=a.device).repeat_interleave(m)
    ib = torch.arange(m, device=a.device).repeat(n)
    pa, pb = a[ia], b[ib]
    inter = _quad_inter_torch(_bev_rect_torch(pa), _bev_rect_torch(pb))
    if three_d:
        ymax = torch.minimum(pa[:, 1], pb[:, 1])
        ymin = torch.maximum(pa[:, 1] - pa[:, 3], pb[:, 1] - pb[:, 3])
        inter = inter * (ymax - ymin).clamp(min=0)
        sa, sb = pa[:, 3] * pa[:, 4] * pa[:, 5], pb[:, 3] * pb[:, 4] * pb[:, 5]
    else:
        sa, sb = pa[:, 4] * pa[:, 5], pb[:, 4] * pb[:, 5]
    union = (sa + sb - inter).clamp(min=1e-12)
    return torch.where(inter > 0, inter / union, torch.zeros_like(inter)).reshape(n, m)


def iou_bev_torch(a, b):
    """Torch twin of :func:`iou_bev` (mode "iou"): box7 (N, 7), (M, 7) -> (N, M).

    Same convention as :func:`iou_bev`; computed on a's device and dtype, differentiable in
    the box parameters almost everywhere (the vertex ordering is treated as constant).
    """
    return _overlap_torch(a, b, three_d=False)


def iou_3d_torch(a, b):
    """Torch twin of :func:`iou_3d` (mode "iou"): box7 (N, 7), (M, 7) -> (N, M)."""
    return _overlap_torch(a, b, three_d=True)
