"""The fused object placed in every frame of its window (PLOT Sec. 3.4: "we further project the
completed pseudo-LiDAR back into each frame's coordinate system"), not only where it was registered.

``fit_track_boxes`` boxes a track in the frames where its fused cloud has a registration to the
reference frame: between its first and last detection. A window frame t outside those gets a box
placed by a rigid motion of a box already fitted (frame s), where that motion is known:

- static object: the camera motion alone, ``inv(cam_to_ref[t]) @ cam_to_ref[s]`` with s the
  nearest boxed frame (the shortest chain of camera motion), for every frame whose camera motion
  was registered (``CameraMotion.ok``). A static object does not move, so this is exact up to the
  camera motion's own error. But "static" is PLOT's 2 m rule over the observed span: a pedestrian
  or a creeping car under it still moves, so the placement is trusted only as far as the object's
  own observed drift allows: frame t is placed only while drift rate x |t - s| <= ``max_drift``
  (``boxes.projected_max_drift``), the rate being its world displacement over its boxed span
  (m / frame). A parked car (drift = depth noise) reaches the whole window, a walker a few frames;
- moving object: its own motion, known only where it was observed: frames strictly between two
  boxed frames (gaps in the span) take the world pose interpolated between them (centre linearly,
  yaw along the shorter arc, by frame index). Nothing before its first or after its last boxed
  frame: a car's motion beyond its observations (braking, turning, leaving) is not known, and a
  constant-velocity guess 10 frames (1 s) out can be metres off, more than the box is wide.

A placed box is kept only where it can be labeled (:func:`labelable`): all corners in front of the
camera, its projected 2D box (the 8 corners' extent) keeps at least ``boxes.projected_min_visible``
of its area inside the image, is at least ``boxes.projected_min_height`` px tall once clipped, and
at least ``boxes.projected_min_unoccluded`` of the fused cloud's points, projected into frame t, are
not behind the frame's depth map (a point whose pixel has no valid depth counts as seen). The KITTI
``truncated`` field is the share of the 2D box's area outside the image (as for every box,
``boxes.to_kitti``); ``occluded`` comes from the same depth test: 0 when >= 80 % of the points are
seen, 1 when >= 50 %, else 2. The boxes are flagged ``projected`` (BoxFlag.PROJECTED).

Frames: camera t's own frame (PLOT's), metres; ``cam_to_ref[t]`` maps camera t to the window's
reference camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plot_train.plot import _geom as G
from plot_train.plot.boxes import FrameBox
from plot_train.plot.motion import yaw_camera_to_world, yaw_world_to_camera

SEEN_FULLY = 0.8  # share of the cloud's points seen -> KITTI occluded 0
SEEN_PARTLY = 0.5  # -> occluded 1; below: 2


@dataclass
class PlacedBox:
    """A box placed in frame t (camera t): the box, its cloud moved with it, from which boxed frame."""

    box: FrameBox
    cloud: np.ndarray
    source: int


def _pose(box: FrameBox) -> np.ndarray:
    """(4, 4) object -> camera: rotation R_y(ry), translation the box's geometric centre."""
    P = np.eye(4)
    P[:3, :3] = G.yaw_to_matrix(box.ry)
    P[:3, 3] = box.location - np.array([0.0, box.dims[0] / 2, 0.0])
    return P


def _box_at(box: FrameBox, centre: np.ndarray, ry: float) -> FrameBox:
    return FrameBox(centre + np.array([0.0, box.dims[0] / 2, 0.0]), box.dims.copy(), float(G.wrap_angle(ry)), [])


def place_static(boxes: dict[int, FrameBox], clouds: dict[int, np.ndarray], cam_to_ref: np.ndarray,
                 cam_ok: np.ndarray, drift_per_frame: float = 0.0, max_drift: float = np.inf) -> dict[int, PlacedBox]:
    """Boxes of a static object in every frame without one whose camera motion is registered, each
    moved from the nearest boxed frame s (also registered) by the camera motion s -> t, while
    ``drift_per_frame`` (m / frame, the object's observed drift) x |t - s| <= ``max_drift`` (m)."""
    src = [s for s in boxes if cam_ok[s]]
    out: dict[int, PlacedBox] = {}
    if not src:
        return out
    for t in range(len(cam_to_ref)):
        if t in boxes or not cam_ok[t]:
            continue
        s = min(src, key=lambda k: (abs(k - t), k))
        if drift_per_frame * abs(t - s) > max_drift:
            continue
        M = G.invert(cam_to_ref[t]) @ cam_to_ref[s]
        b = boxes[s]
        centre = G.transform(M, (b.location - np.array([0.0, b.dims[0] / 2, 0.0]))[None])[0]
        ry = yaw_world_to_camera(yaw_camera_to_world(b.ry, cam_to_ref[s]), cam_to_ref[t])
        out[t] = PlacedBox(_box_at(b, centre, ry), G.transform(M, clouds[s]), s)
    return out


def place_moving(boxes: dict[int, FrameBox], clouds: dict[int, np.ndarray], cam_to_ref: np.ndarray,
                 cam_ok: np.ndarray) -> dict[int, PlacedBox]:
    """Boxes of a moving object in the frames strictly between two boxed frames a < t < b (both with
    registered camera motion): world centre and yaw interpolated by frame index; none outside."""
    src = sorted(s for s in boxes if cam_ok[s])
    out: dict[int, PlacedBox] = {}
    for a, b in zip(src[:-1], src[1:]):
        ba, bb = boxes[a], boxes[b]
        ca = G.transform(cam_to_ref[a], (ba.location - np.array([0.0, ba.dims[0] / 2, 0.0]))[None])[0]
        cb = G.transform(cam_to_ref[b], (bb.location - np.array([0.0, bb.dims[0] / 2, 0.0]))[None])[0]
        ya, yb = yaw_camera_to_world(ba.ry, cam_to_ref[a]), yaw_camera_to_world(bb.ry, cam_to_ref[b])
        for t in range(a + 1, b):
            if t in boxes or not cam_ok[t]:
                continue
            f = (t - a) / (b - a)
            centre_w = (1 - f) * ca + f * cb
            yaw_w = ya + f * float(G.wrap_angle(yb - ya))
            to_t = G.invert(cam_to_ref[t])
            box = _box_at(ba, G.transform(to_t, centre_w[None])[0], yaw_world_to_camera(yaw_w, cam_to_ref[t]))
            M = _pose(box) @ G.invert(_pose(ba))  # box a -> box t, carrying a's cloud
            out[t] = PlacedBox(box, G.transform(M, clouds[a]), a)
    return out


def seen_share(cloud: np.ndarray, depth: np.ndarray, K: np.ndarray) -> float:
    """Share of ``cloud`` (n, 3, camera frame, m) inside the image that the depth map (H, W, m, 0 =
    invalid) does not put behind something nearer: hidden when depth < z - (0.5 m + 0.15 z), a gate
    wide enough for monocular depth noise; no valid depth at the pixel counts as seen. 0.0 when no
    point lands in the image."""
    h, w = depth.shape
    pts = cloud[cloud[:, 2] > 0.1]
    if len(pts) == 0:
        return 0.0
    uv, z = G.project(pts, K)
    u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    if not inside.any():
        return 0.0
    d = depth[v[inside], u[inside]]
    hidden = (d > 0) & (d < z[inside] - (0.5 + 0.15 * z[inside]))
    return float(1.0 - hidden.mean())


def labelable(box: FrameBox, K: np.ndarray, image_wh: tuple[int, int], min_visible: float,
              min_height: float) -> bool:
    """Whether a placed box can be labeled in its frame (module docstring): all 8 corners at z > 0.1 m,
    >= ``min_visible`` of its projected 2D box's area inside the (W, H) image, clipped height >=
    ``min_height`` px."""
    W, H = image_wh
    corners = G.box_corners(box.location[None], box.dims[None], np.array([box.ry]))[0]
    if (corners[:, 2] <= 0.1).any():
        return False
    uv, _ = G.project(corners, K)
    lo, hi = uv.min(0), uv.max(0)
    full = float(np.prod(hi - lo))
    clo, chi = np.maximum(lo, [0.0, 0.0]), np.minimum(hi, [W - 1.0, H - 1.0])
    if full <= 0 or (chi <= clo).any():
        return False
    return float(np.prod(chi - clo)) / full >= min_visible and chi[1] - clo[1] >= min_height


def occlusion_level(seen: float) -> int:
    """KITTI ``occluded`` (0 fully visible, 1 partly, 2 largely) from the share of the cloud seen."""
    return 0 if seen >= SEEN_FULLY else (1 if seen >= SEEN_PARTLY else 2)
