"""From network outputs to 3D detections (plain tensors in a dataclass, one per image)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from .box_coder import HeadingCoder, decode_boxes
from .model import MonoDETROutput


@dataclass
class Detections:
    """N detections of one image (every field has length N along dim 0).

    labels (N,) class ids; scores (N,) >= 0: class probability times the depth confidence
    exp(-log_std) (above 1 where the predicted Laplacian scale is under 1 m); class_scores (N,) the class probability alone; boxes2d (N, 4) XYXY
    pixels of the *network* image; center_uv (N, 2) projected 3D centre, network pixels;
    depth (N,) metres (rect z of the 3D centre); dims (N, 3) metres (h, w, l); alpha (N,)
    observation angle; ry (N,) yaw about +y in [-pi, pi); location (N, 3) KITTI bottom-face centre
    in the rect camera frame, metres.
    """

    labels: Tensor
    scores: Tensor
    class_scores: Tensor
    boxes2d: Tensor
    center_uv: Tensor
    depth: Tensor
    dims: Tensor
    alpha: Tensor
    ry: Tensor
    location: Tensor

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    def to(self, device: torch.device | str) -> Detections:
        return Detections(**{k: v.to(device) for k, v in self.__dict__.items()})


@torch.no_grad()
def decode_detections(outputs: MonoDETROutput, P2: Tensor, image_size: tuple[int, int], *, num_queries: int,
                      heading: HeadingCoder, topk: int = 50, threshold: float = 0.2) -> list[Detections]:
    """Top-``topk`` (query, class) pairs of the final layer whose class probability >= ``threshold``.

    Only the first ``num_queries`` queries (Group-DETR group 0) are read, so a training-mode
    output decodes like an eval-mode one. P2 (B, 3, 4) of the network image; image_size (H, W).
    Following MonoDETR ``decode_helper.py``: top-k over queries x classes, the threshold on the
    class probability, the score multiplied by exp(-log_std), uncapped as there (``decode_helper.py``:
    ``score = score * dets[i, j, -1]``, the last column ``exp(-sigma)``): a cap at 1 would tie every
    detection whose scale is under 1 m at its class probability and so change the ranking AP reads.
    Centre back-projected with P2 including its translation column; ry from alpha
    through the 3D centre (ry = alpha + atan2(x, z)).
    """
    pred = outputs.final.select_queries(num_queries)
    B, Q, K = pred.logits.shape
    prob = pred.logits.float().sigmoid().view(B, Q * K)
    k = min(topk, Q * K)
    top, flat = torch.topk(prob, k, dim=1)
    out = []
    for b in range(B):
        keep = top[b] >= threshold
        q = torch.div(flat[b][keep], K, rounding_mode="floor")
        labels = flat[b][keep] % K
        cls_score = top[b][keep]
        conf = torch.exp(-pred.depth_log_std[b, q].float())
        boxes = pred.boxes[b, q].float()
        depth = pred.depth[b, q].float()
        dims = pred.dims[b, q].float()
        alpha = heading.decode_logits(pred.heading[b, q].float())
        geo = decode_boxes(boxes=boxes, depth=depth, dims=dims, alpha=alpha, P2=P2[b].float(), image_size=image_size)
        out.append(Detections(labels=labels, scores=cls_score * conf, class_scores=cls_score,
                              boxes2d=geo["boxes2d_px"], center_uv=geo["center_uv"], depth=depth, dims=dims,
                              alpha=alpha, ry=geo["ry"], location=geo["location"]))
    return out
