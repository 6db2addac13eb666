"""Hungarian matching of queries to ground truth, one assignment per Group-DETR group."""

from __future__ import annotations

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment
from torch import Tensor

from .box_coder import EncodedBoxes, box_iou_and_giou, cxcylrtb_to_xyxy


def matching_cost(*, logits: Tensor, boxes: Tensor, target: EncodedBoxes, cost_class: float, cost_box: float,
                  cost_giou: float, cost_center: float, focal_alpha: float = 0.25,
                  focal_gamma: float = 2.0) -> Tensor:
    """Cost matrix (Q, N) of one image's Q queries against its N targets.

    class: focal-style cost, alpha (1 - p)^g (-log p) - (1 - alpha) p^g (-log(1 - p)) at the target
    class (Deformable DETR / MonoDETR matcher.py); box: L1 of (l, r, t, b); centre: L1 of the
    projected 3D centre (cx, cy); GIoU: minus the GIoU of the XYXY boxes. Weights from the config.
    """
    p = logits.sigmoid()[:, target.labels]
    eps = 1e-8
    pos = focal_alpha * (1 - p) ** focal_gamma * (-(p + eps).log())
    neg = (1 - focal_alpha) * p ** focal_gamma * (-(1 - p + eps).log())
    c_cls = pos - neg
    c_box = torch.cdist(boxes[:, 2:6], target.boxes[:, 2:6], p=1)
    c_ctr = torch.cdist(boxes[:, :2], target.boxes[:, :2], p=1)
    _, giou = box_iou_and_giou(cxcylrtb_to_xyxy(boxes), cxcylrtb_to_xyxy(target.boxes))
    return cost_class * c_cls + cost_box * c_box + cost_center * c_ctr - cost_giou * giou


@torch.no_grad()
def hungarian_match(*, logits: Tensor, boxes: Tensor, targets: list[EncodedBoxes], groups: int, cost_class: float,
                    cost_box: float, cost_giou: float, cost_center: float,
                    focal_alpha: float = 0.25) -> list[tuple[Tensor, Tensor]]:
    """Match each image's queries to its targets, separately in each of ``groups`` query groups.

    logits (B, Q, K), boxes (B, Q, 6) with Q = groups * q; returns per image (query_idx, target_idx)
    long tensors (indices into all Q queries; each target appears once per group).
    """
    B, Q, _ = logits.shape
    if Q % groups:
        raise ValueError(f"{Q} queries do not split into {groups} groups")
    q = Q // groups
    out = []
    for b in range(B):
        t = targets[b]
        if len(t) == 0:
            out.append((torch.zeros(0, dtype=torch.long), torch.zeros(0, dtype=torch.long)))
            continue
        cost = matching_cost(logits=logits[b].float(), boxes=boxes[b].float(), target=t, cost_class=cost_class,
                             cost_box=cost_box, cost_giou=cost_giou, cost_center=cost_center,
                             focal_alpha=focal_alpha)
        cost = torch.nan_to_num(cost, nan=1e6, posinf=1e6, neginf=-1e6).cpu().numpy()
        qi, ti = [], []
        for g in range(groups):
            r, c = linear_sum_assignment(cost[g * q:(g + 1) * q])
            qi.append(r + g * q)
            ti.append(c)
        out.append((torch.as_tensor(np.concatenate(qi), dtype=torch.long),
                    torch.as_tensor(np.concatenate(ti), dtype=torch.long)))
    return out
