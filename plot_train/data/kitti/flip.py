"""Horizontal flip of KITTI labels with their image (detector augmentation).

Convention: as :mod:`plot_train.geometry.boxes` (flip section): the image is flipped like
``cv2.flip(image, 1)``, pixel u -> W - 1 - u, and K is kept. KITTI labels live in the rectified
camera-0 frame and project through ``P2 = K [I | p2_offset]``, so the location is flipped in
camera 2's frame (location + p2_offset) and shifted back.
"""

from __future__ import annotations

import numpy as np

from plot_train.data.kitti.objects import KittiObject
from plot_train.geometry.boxes import (
    alpha_to_ry,
    flip_horizontal_alpha,
    flip_horizontal_box2d,
    flip_horizontal_location,
)


def is_dont_care_3d(obj: KittiObject) -> bool:
    """True for objects without a 3D box (DontCare rows: location -1000, dims -1)."""
    return bool(np.any(obj.dims <= 0) or obj.location[2] <= -100)


def flip_object(obj: KittiObject, K: np.ndarray, width: int,
                p2_offset: np.ndarray | None = None) -> KittiObject:
    """The label of ``obj`` in the flipped image (same K, image width ``width`` pixels).

    bbox -> (W-1-right, top, W-1-left, bottom); location -> the point that projects onto the
    flipped pixel (y, z kept); alpha -> pi - alpha; ry -> alpha' + atan2(x', z') so that the
    KITTI identity alpha = ry - atan2(x, z) still holds (see
    :func:`plot_train.geometry.boxes.flip_horizontal_box7`). Objects without a 3D box only get
    their bbox flipped. The input is not modified.
    """
    off = np.zeros(3) if p2_offset is None else np.asarray(p2_offset, dtype=np.float64)
    bbox = flip_horizontal_box2d(obj.bbox, width)
    if is_dont_care_3d(obj):
        return KittiObject(type=obj.type, truncated=obj.truncated, occluded=obj.occluded,
                           alpha=obj.alpha, bbox=bbox, dims=obj.dims.copy(),
                           location=obj.location.copy(), ry=obj.ry, score=obj.score)
    loc = flip_horizontal_location(obj.location + off, K, width) - off
    alpha = float(flip_horizontal_alpha(obj.alpha))
    ry = float(alpha_to_ry(alpha, loc[0], loc[2]))
    return KittiObject(type=obj.type, truncated=obj.truncated, occluded=obj.occluded, alpha=alpha,
                       bbox=bbox, dims=obj.dims.copy(), location=loc, ry=ry, score=obj.score)
