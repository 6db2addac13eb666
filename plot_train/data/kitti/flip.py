"""Horizontal flip of KITTI labels with their image and calibration (detector augmentation).

Convention: image pixels (u right, v down) with pixel centres at integer coordinates, so the flip
of an image W pixels wide (``cv2.flip(image, 1)``) maps u -> W - 1 - u. Labels are in KITTI's
rectified camera-0 frame (x right, y down, z forward, metres) and project through
``P2 = K [I | t]`` (t: camera 2's offset). The flip mirrors the world about that frame's y-z plane
(x -> -x) and rewrites P2 so that the mirrored world projects onto the flipped image exactly:

    P2' = F P2 S,  F = [[-1, 0, W - 1], [0, 1, 0], [0, 0, 1]],  S = diag(-1, 1, 1, 1)

i.e. fu, fv, cv unchanged, the principal point cu -> W - 1 - cu and the offset's x mirrored
(t' = (-tx, ty, tz): P2'[0, 3] = (W - 1) tz - P2[0, 3]). A box mirrored in x is the box with
yaw pi - ry (its corners, as a set, mirrored), so its projection through P2' is the flipped 2D
box of its projection through P2, for any principal point and offset. The observation angle
follows: alpha' = ry' - atan2(-x, z) = pi - alpha. Angles are wrapped to [-pi, pi).
(MonoDETR flips boxes and angles the same way and refits P2 in ``Calibration.flip``.)
"""

from __future__ import annotations

import dataclasses

import numpy as np

from plot_train.data.kitti.objects import KittiObject
from plot_train.geometry.boxes import flip_horizontal_alpha, flip_horizontal_box2d
from plot_train.geometry.rotations import wrap_angle

NO_ALPHA = -10.0  # KITTI's "orientation unknown" value of the alpha column


def is_dont_care_3d(obj: KittiObject) -> bool:
    """True for objects without a 3D box (DontCare rows: location -1000, dims -1)."""
    return bool(np.any(obj.dims <= 0) or obj.location[2] <= -100)


def flip_P2(P2: np.ndarray, width: int) -> np.ndarray:
    """(3, 4) projection of the flipped image (``width`` pixels) for the x-mirrored rect frame
    (module docstring: cu -> W - 1 - cu, camera offset's x mirrored)."""
    F = np.array([[-1.0, 0.0, width - 1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    S = np.diag([-1.0, 1.0, 1.0, 1.0])
    return F @ np.asarray(P2, dtype=np.float64) @ S


def flip_object(obj: KittiObject, width: int) -> KittiObject:
    """The label of ``obj`` in the flipped image (``width`` pixels) of the x-mirrored world,
    to be used with :func:`flip_P2` of the frame's P2 (module docstring).

    bbox -> (W - 1 - right, top, W - 1 - left, bottom); location (x, y, z) -> (-x, y, z);
    ry -> pi - ry; alpha -> pi - alpha (both wrapped to [-pi, pi)). Objects without a 3D box
    (:func:`is_dont_care_3d`) keep their 3D fields, and an unknown alpha (-10) stays -10.
    The input is not modified.
    """
    bbox = flip_horizontal_box2d(obj.bbox, width)
    alpha = obj.alpha if obj.alpha <= NO_ALPHA + 1e-6 else float(flip_horizontal_alpha(obj.alpha))
    if is_dont_care_3d(obj):
        return dataclasses.replace(obj, bbox=bbox, alpha=alpha, dims=obj.dims.copy(), location=obj.location.copy())
    return dataclasses.replace(obj, bbox=bbox, alpha=alpha, dims=obj.dims.copy(),
                               location=obj.location * np.array([-1.0, 1.0, 1.0]), ry=wrap_angle(np.pi - obj.ry))
