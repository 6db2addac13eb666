"""Slow, independent polygon-clipping reference for the IoU tests (no numpy vectorisation, no torch)."""

from __future__ import annotations

import math


def _clip(subject: list, a: tuple, b: tuple) -> list:
    """Sutherland-Hodgman: keep the part of polygon ``subject`` left of the directed line a->b."""
    def side(p):
        return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])

    out = []
    n = len(subject)
    for i in range(n):
        cur, nxt = subject[i], subject[(i + 1) % n]
        sc, sn = side(cur), side(nxt)
        if sc >= 0:
            out.append(cur)
        if (sc >= 0) != (sn >= 0):
            t = sc / (sc - sn)
            out.append((cur[0] + t * (nxt[0] - cur[0]), cur[1] + t * (nxt[1] - cur[1])))
    return out


def _area(poly: list) -> float:
    return 0.5 * sum(p[0] * q[1] - q[0] * p[1] for p, q in zip(poly, poly[1:] + poly[:1])) if poly else 0.0


def _rect(box):
    """Corners of a box7's BEV rectangle computed from the KITTI rotation about +y, by hand."""
    x, _, z, _, w, length, ry = box
    pts = []
    for u, v in ((length / 2, w / 2), (-length / 2, w / 2), (-length / 2, -w / 2), (length / 2, -w / 2)):
        # R_y(ry) @ (u, 0, v): x' = cos*u + sin*v, z' = -sin*u + cos*v (KITTI devkit toPolygon)
        pts.append((x + math.cos(ry) * u + math.sin(ry) * v, z - math.sin(ry) * u + math.cos(ry) * v))
    if _area(pts) < 0:
        pts = pts[::-1]
    return pts


def ref_bev_inter(a, b) -> float:
    poly = _rect(a)
    clip = _rect(b)
    for i in range(4):
        poly = _clip(poly, clip[i], clip[(i + 1) % 4])
        if not poly:
            return 0.0
    return abs(_area(poly))


def ref_iou(a, b, three_d: bool) -> float:
    inter = ref_bev_inter(a, b)
    if three_d:
        inter *= max(0.0, min(a[1], b[1]) - max(a[1] - a[3], b[1] - b[3]))
        va, vb = a[3] * a[4] * a[5], b[3] * b[4] * b[5]
    else:
        va, vb = a[4] * a[5], b[4] * b[5]
    return inter / (va + vb - inter) if inter > 0 else 0.0
