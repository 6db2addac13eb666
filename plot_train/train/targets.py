"""KITTI objects <-> the detector's targets and detections (the one bridge between the two).

Frames: ``P2_src`` projects the rect frame into the (possibly flipped) *source* image; ``A``
(3x3) maps source pixels to the augmented network image; ``P2_net`` is what the network is told
(the un-augmented resize, MonoDETR keeps the calibration fixed under scale augmentation and scales
depth instead).
"""

from __future__ import annotations

import numpy as np
import torch
from monodetr import Detections, EncodedBoxes, HeadingCoder, encode_boxes

from plot_train.data.kitti.objects import KittiObject
from plot_train.geometry.boxes import ry_to_alpha
from plot_train.train.config import FilterConfig


def kitti_level_ok(obj: KittiObject, f: FilterConfig) -> bool:
    """Not KITTI level 'UnKnown': truncation, occlusion and 2D height (bottom - top + 1 px, as
    MonoDETR ``kitti_utils.get_kitti_obj_level``) within the loosest (Hard) limits."""
    height = obj.bbox[3] - obj.bbox[1] + 1
    return obj.truncated <= f.max_truncation and obj.occluded <= f.max_occlusion and height >= f.min_height


def encode_objects(objects: list[KittiObject], *, classes: tuple[str, ...], P2_src: np.ndarray, A: np.ndarray,
                   image_wh: tuple[int, int], crop_scale: float, filters: FilterConfig,
                   heading: HeadingCoder) -> EncodedBoxes:
    """Filter and encode the objects of one frame (see the module docstring for frames).

    image_wh = (W, H) pixels of the network image. Filters: :class:`FilterConfig` (class listed,
    level, depth range, projected 3D centre inside the network image, l / r / t / b >= 0).
    """
    W, H = image_wh
    P2_aug = A @ P2_src
    keep = []
    for o in objects:
        if o.type not in classes or not kitti_level_ok(o, filters):
            continue
        if not (filters.min_depth <= o.location[2] <= filters.max_depth):
            continue
        keep.append(o)
    if not keep:
        return EncodedBoxes.empty()
    loc = np.stack([o.location for o in keep])
    dims = np.stack([o.dims for o in keep])
    ry = np.array([o.ry for o in keep])
    bb = np.stack([o.bbox for o in keep])
    corners = np.stack([bb[:, [0, 1]], bb[:, [2, 3]]], 1)  # (N, 2, 2) source pixels
    corners = corners @ A[:2, :2].T + A[:2, 2]
    boxes_px = corners.reshape(-1, 4)
    labels = np.array([classes.index(o.type) for o in keep])
    image_hw = (H, W)  # monodetr's image_size is (H, W), the tensor order
    enc = encode_boxes(labels=torch.as_tensor(labels), location=torch.as_tensor(loc, dtype=torch.float64),
                       dims=torch.as_tensor(dims, dtype=torch.float64), ry=torch.as_tensor(ry, dtype=torch.float64),
                       boxes2d_px=torch.as_tensor(boxes_px, dtype=torch.float64),
                       P2=torch.as_tensor(P2_aug, dtype=torch.float64), image_size=image_hw, heading=heading,
                       depth_scale=crop_scale)
    c = enc.boxes[:, :2] * torch.tensor([W, H])
    ok = (c[:, 0] >= 0) & (c[:, 0] < W) & (c[:, 1] >= 0) & (c[:, 1] < H) & (enc.boxes[:, 2:] >= 0).all(1)
    return EncodedBoxes(**{k: v[ok] for k, v in enc.__dict__.items()})


def detections_to_objects(det: Detections, *, classes: tuple[str, ...], net_to_image: np.ndarray,
                          image_wh: tuple[int, int]) -> list[KittiObject]:
    """Detections of one image -> KITTI objects of the *original* image.

    net_to_image (3, 3) maps network pixels to original pixels (the inverse of the un-augmented
    resize); image_wh = (W, H) pixels of the original image; 2D boxes are clipped to it. The 3D box is
    already in the rect frame (decoded with the network P2, which describes the same camera).
    alpha is recomputed from the 3D box as ry - atan2(x, z) (the KITTI definition).
    """
    W, H = image_wh
    out = []
    d = det.to("cpu")
    for i in range(len(d)):
        x1, y1, x2, y2 = d.boxes2d[i].double().numpy()
        p = np.array([[x1, y1, 1.0], [x2, y2, 1.0]]) @ net_to_image.T
        bbox = np.array([np.clip(p[0, 0], 0, W - 1), np.clip(p[0, 1], 0, H - 1),
                         np.clip(p[1, 0], 0, W - 1), np.clip(p[1, 1], 0, H - 1)])
        loc = d.location[i].double().numpy()
        ry = float(d.ry[i])
        alpha = float(ry_to_alpha(ry, loc[0], loc[2]))
        dims = np.maximum(d.dims[i].double().numpy(), 0.05)
        out.append(KittiObject(type=classes[int(d.labels[i])], truncated=0.0, occluded=0, alpha=alpha,
                               bbox=bbox, dims=dims, location=loc, ry=ry, score=float(d.scores[i])))
    return out
