"""Ground-truth labels of a rendered frame: KITTI boxes, truncation, occlusion, 2D boxes, DontCare.

Label policy (also in docs/bench/synthetic.md):
    * location / dims / ry: the object's exact box in the camera frame (KITTI convention).
    * 2D box: the extent of the object's *visible* instance mask (what KITTI's 2D boxes show),
      as (u_min - 0.5, v_min - 0.5, u_max + 0.5, v_max + 0.5) pixel edges (pixel centres at
      integer coordinates) clipped to [0, W - 1] x [0, H - 1].
    * truncation: 1 - area(projected 3D box clipped to the image) / area(projected 3D box), the
      box clipped at the near plane z = 0.1 m first.
    * occlusion: visible fraction f = visible pixels / pixels the object would cover inside the
      image with nothing in front (object ray-cast alone); 0 if f >= 0.8, 1 if f >= 0.4, else 2
      (``WorldConfig.occlusion_thresholds``; the dense scene's 0.9 / 0.65 are where KITTI's own
      annotators switch level, measured on replayed KITTI tracking: config.OCCLUSION_RULES).
      Level 3 (unknown) is never used.
    * not written: no visible pixel, or bottom centre less than 0.5 m in front of the camera.
    * DontCare (type DontCare, track id -1, bbox only): depth z > 70 m, visible 2D box height
      < 15 px at 375 rows (scaled with the image height), or f < ``dontcare_min_visible``
      (dense scene 0.1: no annotator draws a box for a car hidden that much; classic 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plot_train.data.kitti.objects import KittiObject
from plot_train.data.synthetic.render import Renderer, RenderResult
from plot_train.data.synthetic.world import World
from plot_train.geometry.boxes import box2d_from_corners, box_corners
from plot_train.geometry.rotations import wrap_angle

WRITTEN_NONE, WRITTEN_LABEL, WRITTEN_DONTCARE = 0, 1, 2


@dataclass
class FrameTruth:
    """Per-agent truth of one frame. Length rule: every array has len(world.agents) rows.

    box7 (N, 7) camera-frame [x, y, z, h, w, l, ry]; bbox (N, 4) visible-mask ltrb (0 if none);
    visible_px / amodal_px (N,); truncation (N,); occlusion (N,) level; written (N,) 0/1/2
    (none / label / DontCare).
    """

    box7: np.ndarray
    bbox: np.ndarray
    visible_px: np.ndarray
    amodal_px: np.ndarray
    truncation: np.ndarray
    occlusion: np.ndarray
    written: np.ndarray


def camera_yaw(cam_to_world: np.ndarray) -> np.ndarray:
    """Yaw about +y of level camera poses (..., 4, 4): R = R_y(yaw), yaw = atan2(R[0, 2], R[0, 0])."""
    return np.arctan2(cam_to_world[..., 0, 2], cam_to_world[..., 0, 0])


def agent_boxes_cam(world: World, t: int) -> np.ndarray:
    """(N, 7) box7 of every agent at frame ``t`` in camera t's frame."""
    c2w = world.cam_to_world[t]
    w2c = np.linalg.inv(c2w)
    yaw = camera_yaw(c2w)
    out = np.zeros((len(world.agents), 7))
    for i, a in enumerate(world.agents):
        p = w2c @ np.array([a.x[t], 0.0, a.z[t], 1.0])
        out[i, :3] = p[:3]
        out[i, 3:6] = a.dims
        out[i, 6] = wrap_angle(a.ry[t] - yaw)
    return out


def _bbox_unclipped(corners: np.ndarray, K: np.ndarray) -> np.ndarray:
    """ltrb of projected boxes (N, 4) without clipping to the image (near-plane clipped)."""
    off = 1.0e5  # shift the principal point so nothing reaches the clip limits, then shift back
    Ks = K.copy()
    Ks[0, 2] += off
    Ks[1, 2] += off
    b = box2d_from_corners(corners, Ks, int(4 * off), int(4 * off))
    return b - off


def annotate_frame(world: World, renderer: Renderer, t: int, render: RenderResult) -> FrameTruth:
    """Truth of frame ``t`` from its rendering (instance map) and extra per-object ray casts."""
    cfg = world.config
    H, W = cfg.height, cfg.width
    K = cfg.K
    N = len(world.agents)
    box7 = agent_boxes_cam(world, t)
    bbox = np.zeros((N, 4))
    vis = np.zeros(N)
    amodal = np.zeros(N)
    trunc = np.zeros(N)
    occ = np.zeros(N, np.int64)
    written = np.zeros(N, np.int64)
    if N == 0:
        return FrameTruth(box7, bbox, vis, amodal, trunc, occ, written)
    counts = np.bincount(render.instance.reshape(-1), minlength=N + 2)
    corners = box_corners(box7[:, :3], box7[:, 3:6], box7[:, 6])
    clipped = box2d_from_corners(corners, K, W, H)
    full = _bbox_unclipped(corners, K)
    t0, t1 = cfg.occlusion_thresholds
    min_h = cfg.dontcare_min_height * H / 375.0
    for i, a in enumerate(world.agents):
        vis[i] = counts[a.track_id + 1] if a.track_id + 1 < len(counts) else 0
        z = box7[i, 2]
        if vis[i] == 0 or z < 0.5:
            continue
        vv, uu = np.nonzero(render.instance == a.track_id + 1)
        bbox[i] = [max(uu.min() - 0.5, 0.0), max(vv.min() - 0.5, 0.0), min(uu.max() + 0.5, W - 1.0),
                   min(vv.max() + 0.5, H - 1.0)]
        fa = max((full[i, 2] - full[i, 0]) * (full[i, 3] - full[i, 1]), 1e-9)
        ca = max(clipped[i, 2] - clipped[i, 0], 0.0) * max(clipped[i, 3] - clipped[i, 1], 0.0)
        trunc[i] = float(np.clip(1.0 - ca / fa, 0.0, 1.0))
        u0, v0 = int(np.floor(clipped[i, 0])), int(np.floor(clipped[i, 1]))
        u1, v1 = int(np.ceil(clipped[i, 2])) + 1, int(np.ceil(clipped[i, 3])) + 1
        amodal[i] = max(renderer.amodal_pixels(i, t, (u0, v0, min(u1, W), min(v1, H))), vis[i])
        f = vis[i] / amodal[i]
        occ[i] = 0 if f >= t0 else 1 if f >= t1 else 2
        height = bbox[i, 3] - bbox[i, 1]
        hidden = f < cfg.dontcare_min_visible
        written[i] = WRITTEN_DONTCARE if (z > cfg.dontcare_max_depth or height < min_h or hidden) else WRITTEN_LABEL
    return FrameTruth(box7, bbox, vis, amodal, trunc, occ, written)


def truth_to_objects(world: World, truth: FrameTruth) -> list[tuple[int, KittiObject]]:
    """(track_id, KittiObject) pairs of a frame's written objects; DontCare gets track id -1."""
    out = []
    for i, a in enumerate(world.agents):
        w = truth.written[i]
        if w == WRITTEN_NONE:
            continue
        if w == WRITTEN_DONTCARE:
            out.append((-1, KittiObject("DontCare", -1.0, -1, -10.0, truth.bbox[i], (-1.0, -1.0, -1.0),
                                        (-1000.0, -1000.0, -1000.0), -10.0)))
            continue
        b = truth.box7[i]
        alpha = float(wrap_angle(b[6] - np.arctan2(b[0], b[2])))
        out.append((a.track_id, KittiObject(
            a.cls, round(float(truth.truncation[i]), 2), int(truth.occlusion[i]), alpha, truth.bbox[i],
            b[3:6], b[:3], float(b[6]),
        )))
    return out
