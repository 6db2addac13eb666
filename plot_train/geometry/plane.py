"""A ground plane by RANSAC with an orientation prior (camera frames: x right, y down, z forward, metres).

``fit_ground_plane(points, ...)`` finds the plane ``n . X = d`` (``n`` unit, pointing down, +y-ish;
``d`` > 0 is the camera's height above it) holding the most of ``points`` within ``band`` metres,
among planes whose normal is within ``max_tilt_deg`` of ``up_axis`` (the camera's down axis, +y)
and that pass at least ``min_height`` metres below the camera. The prior is what makes this a
*ground* plane and not a wall or a truck's side; it holds for a camera on a vehicle or a person,
not for one looking straight down (the caller falls back to no ground then: ``ok`` False).

Failure is a value: fewer than 3 points, no hypothesis within the prior, or fewer than
``min_points`` on the best plane give ``ok=False`` and a reason; same inputs and seed, same result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Plane:
    """``normal`` (3,) unit, ``height`` (m, >= 0): points X on it satisfy normal . X = height.
    ``inliers`` (N,) bool over the input (within the band); ``ok`` False with ``reason`` on failure."""

    normal: np.ndarray
    height: float
    inliers: np.ndarray
    ok: bool
    reason: str = ""

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (m) of (N,3) points: > 0 above the plane (toward the camera)."""
        return self.height - np.asarray(points, np.float64) @ self.normal


def fit_ground_plane(points: np.ndarray, *, band: float = 0.15, max_tilt_deg: float = 30.0,
                     min_height: float = 0.5, min_points: int = 10, iterations: int = 200,
                     seed: int = 0, up_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)) -> Plane:
    """RANSAC ground plane of (N,3) camera-frame points (module docstring); a least-squares refit
    (the smallest principal axis of the inliers) follows the best hypothesis."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    finite = np.isfinite(p).all(1)
    empty = np.zeros(len(p), bool)
    axis = np.asarray(up_axis, np.float64) / np.linalg.norm(up_axis)
    if finite.sum() < 3:
        return Plane(axis, 0.0, empty, False, f"fewer than 3 finite points ({int(finite.sum())})")
    idx = np.flatnonzero(finite)
    rng = np.random.default_rng(seed)
    tri = np.stack([rng.choice(idx, 3, replace=False) for _ in range(max(1, int(iterations)))])
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    good = norm > 1e-9
    n = np.where(good[:, None], n / np.where(good, norm, 1.0)[:, None], axis)
    n *= np.where(n @ axis < 0, -1.0, 1.0)[:, None]  # orient toward the down axis
    h = np.einsum("ki,ki->k", n, a)
    good &= (n @ axis >= np.cos(np.radians(max_tilt_deg))) & (h >= min_height)
    if not good.any():
        return Plane(axis, 0.0, empty, False, "no plane within the orientation and height prior")
    dist = np.abs(p[idx] @ n[good].T - h[good][None])  # (n_pts, n_good)
    best = int(np.argmax((dist < band).sum(0)))
    normal, height = n[good][best], float(h[good][best])
    inl = finite & (np.abs(np.where(finite[:, None], p, 0.0) @ normal - height) < band)
    if inl.sum() >= 3:
        n2, h2 = _refit(p[inl], normal)
        if n2 @ axis >= np.cos(np.radians(max_tilt_deg)) and h2 >= min_height:  # the refit keeps the prior
            normal, height = n2, h2
            inl = finite & (np.abs(np.where(finite[:, None], p, 0.0) @ normal - height) < band)
    if inl.sum() < min_points:
        return Plane(normal, height, inl, False, f"{int(inl.sum())} points on the best plane (< {min_points})")
    return Plane(normal, height, inl, True)


def _refit(points: np.ndarray, hint: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane of (n,3) points, normal oriented like ``hint``."""
    mu = points.mean(0)
    _, _, vt = np.linalg.svd(points - mu, full_matrices=False)
    normal = vt[-1] * (1.0 if vt[-1] @ hint >= 0 else -1.0)
    return normal, float(normal @ mu)
