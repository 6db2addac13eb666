"""How boxes, headings and depths are encoded for the network, and back.

Every encoding is named here once (an Enum member with its docstring, or a small coder class);
the rest of the package refers to these names instead of slicing tensors by position.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import torch
from torch import Tensor

from .calib import image_to_rect, project_rect_to_image, wrap_angle


class BoxEncoding(enum.Enum):
    """Layouts of the last dimension of a 2D box tensor."""

    CENTER3D_LRTB = "center3d_lrtb"
    """(cx, cy, l, r, t, b), all divided by the network image (W, H): (cx, cy) is the *projected 3D
    box centre*, l / r the distances from cx to the 2D box's left / right edge, t / b from cy to its
    top / bottom edge (MonoDETR's ``boxes_3d`` target, ``kitti_dataset.py``). This is what the
    network predicts (``pred_boxes``); all six are in [0, 1] after its sigmoid."""

    XYXY = "xyxy"
    """(left, top, right, bottom) in the same units as the input (normalised or pixels)."""


def cxcylrtb_to_xyxy(boxes: Tensor) -> Tensor:
    """CENTER3D_LRTB -> XYXY (same units)."""
    cx, cy, left, right, top, bottom = boxes.unbind(-1)
    return torch.stack([cx - left, cy - top, cx + right, cy + bottom], dim=-1)


def box_iou_and_giou(a: Tensor, b: Tensor) -> tuple[Tensor, Tensor]:
    """Pairwise IoU and generalised IoU of XYXY boxes a (N, 4) and b (M, 4) -> two (N, M)."""
    area_a = (a[:, 2] - a[:, 0]).clamp(min=0) * (a[:, 3] - a[:, 1]).clamp(min=0)
    area_b = (b[:, 2] - b[:, 0]).clamp(min=0) * (b[:, 3] - b[:, 1]).clamp(min=0)
    lt = torch.max(a[:, None, :2], b[None, :, :2])
    rb = torch.min(a[:, None, 2:], b[None, :, 2:])
    inter = (rb - lt).clamp(min=0).prod(-1)
    union = area_a[:, None] + area_b[None, :] - inter
    iou = inter / union.clamp(min=1e-9)
    lt_c = torch.min(a[:, None, :2], b[None, :, :2])
    rb_c = torch.max(a[:, None, 2:], b[None, :, 2:])
    hull = (rb_c - lt_c).clamp(min=0).prod(-1)
    giou = iou - (hull - union) / hull.clamp(min=1e-9)
    return iou, giou


@dataclass(frozen=True)
class HeadingCoder:
    """Observation angle alpha as ``num_bins`` classes plus a residual inside the bin.

    Bin k is centred at k * 2pi / num_bins (k = 0 centred at alpha = 0); residual in
    [-pi / num_bins, pi / num_bins). MonoDETR ``lib/datasets/utils.py`` angle2class / class2angle
    use 12 bins with this layout. The network outputs ``num_bins`` logits then ``num_bins``
    residuals (one per bin; only the ground-truth bin's residual is trained).
    """

    num_bins: int = 12

    @property
    def bin_size(self) -> float:
        return 2 * math.pi / self.num_bins

    def encode(self, alpha: Tensor) -> tuple[Tensor, Tensor]:
        """alpha (N,) radians -> (bin (N,) long, residual (N,) radians)."""
        shifted = torch.remainder(alpha + self.bin_size / 2, 2 * math.pi)
        cls = torch.div(shifted, self.bin_size, rounding_mode="floor").long().clamp(max=self.num_bins - 1)
        res = shifted - (cls.to(alpha.dtype) * self.bin_size + self.bin_size / 2)
        return cls, res

    def decode(self, cls: Tensor, res: Tensor) -> Tensor:
        """(bin, residual) -> alpha in [-pi, pi)."""
        return wrap_angle(cls.to(res.dtype) * self.bin_size + res)

    def decode_logits(self, heading: Tensor) -> Tensor:
        """Network heading output (..., 2 * num_bins) -> alpha (...): argmax bin plus its residual."""
        logits, residuals = heading[..., : self.num_bins], heading[..., self.num_bins:]
        cls = logits.argmax(-1)
        res = torch.gather(residuals, -1, cls.unsqueeze(-1)).squeeze(-1)
        return self.decode(cls, res)


@dataclass(frozen=True)
class DepthBins:
    """Linear-increasing discretisation (LID) of depth, as in CaDDN / MonoDETR's depth predictor.

    Bin widths grow linearly: with ``bin_size = 2 (max - min) / (n (n + 1))``, bin i spans
    [min + bin_size i (i + 1) / 2, min + bin_size (i + 1) (i + 2) / 2). Index n (one past the last)
    is the out-of-range class (background, too near, too far, invalid).
    Bin values (the depth a bin stands for in the weighted depth map) follow MonoDETR
    ``depth_predictor.py``: ``(i + 0.5)^2 * bin_size / 2 - bin_size / 8 + min``, which is exactly the
    *lower edge* of bin i (continuous index i), and ``max`` for the out-of-range bin.
    """

    num_bins: int = 80
    depth_min: float = 1e-3
    depth_max: float = 60.0

    @property
    def bin_size(self) -> float:
        return 2 * (self.depth_max - self.depth_min) / (self.num_bins * (1 + self.num_bins))

    def values(self) -> Tensor:
        """(num_bins + 1,) metres."""
        i = torch.arange(self.num_bins, dtype=torch.float32)
        v = (i + 0.5) ** 2 * self.bin_size / 2 - self.bin_size / 8 + self.depth_min
        return torch.cat([v, torch.tensor([self.depth_max], dtype=torch.float32)])

    def to_index(self, depth: Tensor) -> Tensor:
        """Depth (metres, any shape) -> class index (long), out-of-range -> num_bins."""
        cont = -0.5 + 0.5 * torch.sqrt(1 + 8 * (depth - self.depth_min) / self.bin_size)
        bad = (cont < 0) | (cont >= self.num_bins) | ~torch.isfinite(cont)
        idx = torch.where(bad, torch.full_like(cont, self.num_bins), cont.floor())
        return idx.long()


@dataclass
class EncodedBoxes:
    """Network targets of N objects of one image (the field a loss reads is named, never sliced).

    labels (N,) long class ids; boxes (N, 6) BoxEncoding.CENTER3D_LRTB normalised by the network
    image; depth (N,) metres (rect z of the 3D box centre, already scaled by any augmentation);
    dims (N, 3) metres (h, w, l); heading_bin (N,) long, heading_res (N,) radians (alpha);
    boxes2d_px (N, 4) XYXY network pixels (the depth-map target's regions).
    """

    labels: Tensor
    boxes: Tensor
    depth: Tensor
    dims: Tensor
    heading_bin: Tensor
    heading_res: Tensor
    boxes2d_px: Tensor

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    def to(self, device: torch.device | str) -> EncodedBoxes:
        return EncodedBoxes(**{k: v.to(device) for k, v in self.__dict__.items()})

    @staticmethod
    def empty() -> EncodedBoxes:
        z = torch.zeros
        return EncodedBoxes(labels=z(0, dtype=torch.long), boxes=z(0, 6), depth=z(0), dims=z(0, 3),
                            heading_bin=z(0, dtype=torch.long), heading_res=z(0), boxes2d_px=z(0, 4))


def encode_boxes(*, labels: Tensor, location: Tensor, dims: Tensor, ry: Tensor, boxes2d_px: Tensor,
                 P2: Tensor, image_size: tuple[int, int], heading: HeadingCoder,
                 depth_scale: float = 1.0) -> EncodedBoxes:
    """KITTI boxes -> network targets.

    Convention: location (N, 3) is the KITTI *bottom-face* centre in the rect camera frame (metres),
    dims (N, 3) = (h, w, l) metres, ry (N,) yaw about +y; boxes2d_px (N, 4) XYXY in network pixels;
    P2 (3, 4) of the network image; image_size = (H, W) of the network image.
    The 3D centre is location - (0, h/2, 0) (y points down). alpha = ry - atan2(x, z) of the 3D
    centre (the KITTI definition). ``depth_scale`` multiplies the depth target (MonoDETR's
    ``depth_scale: normal`` augmentation: depth * crop_scale).
    """
    H, W = image_size
    center = location.clone()
    center[:, 1] = center[:, 1] - dims[:, 0] / 2
    uv, _ = project_rect_to_image(center, P2)
    norm = torch.tensor([W, H], dtype=uv.dtype)
    c = uv / norm
    left = c[:, 0] - boxes2d_px[:, 0] / W
    right = boxes2d_px[:, 2] / W - c[:, 0]
    top = c[:, 1] - boxes2d_px[:, 1] / H
    bottom = boxes2d_px[:, 3] / H - c[:, 1]
    boxes = torch.stack([c[:, 0], c[:, 1], left, right, top, bottom], dim=-1)
    alpha = wrap_angle(ry - torch.atan2(center[:, 0], center[:, 2]))
    hb, hr = heading.encode(alpha)
    return EncodedBoxes(labels=labels.long(), boxes=boxes.float(), depth=(center[:, 2] * depth_scale).float(),
                        dims=dims.float(), heading_bin=hb, heading_res=hr.float(),
                        boxes2d_px=boxes2d_px.float())


def decode_boxes(*, boxes: Tensor, depth: Tensor, dims: Tensor, alpha: Tensor, P2: Tensor,
                 image_size: tuple[int, int]) -> dict[str, Tensor]:
    """Network-space boxes of one image -> KITTI quantities (inverse of :func:`encode_boxes`).

    boxes (N, 6) CENTER3D_LRTB normalised; depth (N,) metres of the 3D centre; dims (N, 3) hwl;
    alpha (N,); P2 (3, 4) of the network image; image_size (H, W).
    Returns ``boxes2d_px`` (N, 4) XYXY network pixels, ``center_uv`` (N, 2), ``location`` (N, 3)
    bottom-face centre (rect frame, metres), ``ry`` (N,) = alpha + atan2(x, z) wrapped to [-pi, pi).
    """
    H, W = image_size
    scale = torch.tensor([W, H, W, W, H, H], dtype=boxes.dtype, device=boxes.device)
    px = boxes * scale
    center_uv = px[:, :2]
    center = image_to_rect(center_uv, depth, P2)
    location = center.clone()
    location[:, 1] = location[:, 1] + dims[:, 0] / 2
    ry = wrap_angle(alpha + torch.atan2(center[:, 0], center[:, 2]))
    return {"boxes2d_px": cxcylrtb_to_xyxy(px), "center_uv": center_uv, "location": location, "ry": ry}
