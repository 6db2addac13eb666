"""Set-prediction losses of the detector, with the official KITTI weights (see config.LossConfig).

Every term is normalised by the number of matched boxes (summed over Group-DETR groups), as in
Deformable DETR / MonoDETR ``monodetr.py`` SetCriterion. Terms per decoder layer: ``class``
(sigmoid focal), ``box`` (L1 of l, r, t, b), ``giou``, ``center`` (L1 of the projected 3D
centre), ``depth`` (Laplacian aleatoric uncertainty: sqrt(2) exp(-s) |d - d*| + s),
``dims`` (dimension-aware L1: |x - x*| / x*, rescaled to the plain L1's magnitude),
``heading`` (bin cross-entropy + L1 of the true bin's residual); once per image ``depth_map``
(softmax focal loss over LID bins of a depth map drawn from the 2D boxes, foreground weight 13).
With ``depth_branch_weight`` > 0 (not official: MonoDETR supervises the mean alone) two more
terms per layer, ``depth_direct`` / ``depth_centre`` (the depth map read at the centre): the same
Laplacian loss on each estimate alone, with the log-scale detached (it is learnt by the mean's
term), so that neither can sit metres off while the other cancels it in the mean. The geometric
estimate h * f / (2D height) gets no term of its own: it has no parameters of its own (h and the
2D box have their targets), and through the box height its depth gradient is ~100x the box L1's
for a 20-pixel car (d depth / d height = -depth / height), so a term on it would bend the 2D boxes
to fit the labels' depths.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch import Tensor

from .box_coder import DepthBins, EncodedBoxes, box_iou_and_giou, cxcylrtb_to_xyxy
from .config import LossConfig, MatcherConfig
from .matcher import hungarian_match
from .model import LayerPrediction, MonoDETROutput

TERMS = ("class", "box", "giou", "center", "depth", "dims", "heading")
BRANCH_TERMS = {"depth_direct": "depth_direct", "depth_centre": "depth_map"}
"""Per-branch depth loss name -> the LayerPrediction field it reads."""


@dataclass
class LossOutput:
    """terms: named *weighted* losses ('class', ..., 'depth_map', and 'aux{i}/class' ... for the
    earlier decoder layers); total: their sum; unweighted: the same names before weighting."""

    terms: dict[str, Tensor]
    unweighted: dict[str, Tensor]
    total: Tensor


def sigmoid_focal_loss(logits: Tensor, targets: Tensor, alpha: float, gamma: float) -> Tensor:
    """Element-wise binary focal loss (RetinaNet), summed over everything."""
    p = logits.sigmoid()
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    p_t = p * targets + (1 - p) * (1 - targets)
    loss = ce * (1 - p_t) ** gamma
    a_t = alpha * targets + (1 - alpha) * (1 - targets)
    return (a_t * loss).sum()


def depth_map_targets(targets: list[EncodedBoxes], shape: tuple[int, int], stride: float,
                      device: torch.device) -> Tensor:
    """(B, H, W) metres: each target's 2D box filled with its depth, nearer boxes painted last; 0 elsewhere.

    After CaDDN / MonoDETR ``ddn_loss.py``: boxes scaled to the map, floor of the top-left and ceil of
    the bottom-right corner, sorted far to near so that the nearest object owns overlapping pixels.
    """
    H, W = shape
    out = torch.zeros(len(targets), H, W, device=device)
    for b, t in enumerate(targets):
        if len(t) == 0:
            continue
        order = torch.argsort(t.depth, descending=True)
        for i in order.tolist():
            x1, y1, x2, y2 = (t.boxes2d_px[i] / stride).tolist()
            u0, v0 = max(int(x1 // 1), 0), max(int(y1 // 1), 0)
            u1, v1 = min(int(-(-x2 // 1)), W), min(int(-(-y2 // 1)), H)
            if u1 > u0 and v1 > v0:
                out[b, v0:v1, u0:u1] = t.depth[i]
    return out


def depth_map_loss(logits: Tensor, targets: list[EncodedBoxes], bins: DepthBins, image_height: int,
                   cfg: LossConfig) -> Tensor:
    """Softmax focal loss of the LID depth bins; pixels inside boxes weighted fg, the rest bg,
    normalised by the number of pixels (CaDDN Balancer, fg 13 / bg 1)."""
    B, K, H, W = logits.shape
    stride = image_height / H
    depth = depth_map_targets(targets, (H, W), stride, logits.device)
    fg = depth > 0
    idx = bins.to_index(depth)  # background (0 m) -> out-of-range bin
    logp = F.log_softmax(logits.float(), dim=1)
    logp_t = torch.gather(logp, 1, idx.unsqueeze(1)).squeeze(1)
    p_t = logp_t.exp()
    loss = -cfg.focal_alpha * (1 - p_t) ** cfg.focal_gamma * logp_t
    w = torch.where(fg, torch.full_like(loss, cfg.depth_map_fg_weight), torch.full_like(loss, cfg.depth_map_bg_weight))
    return (loss * w).sum() / loss.numel()


def _layer_losses(pred: LayerPrediction, targets: list[EncodedBoxes], indices: list[tuple[Tensor, Tensor]],
                  num_boxes: float, cfg: LossConfig, num_heading_bins: int) -> dict[str, Tensor]:
    device = pred.logits.device
    B, Q, K = pred.logits.shape
    bidx = torch.cat([torch.full_like(q, b) for b, (q, _) in enumerate(indices)]).to(device)
    qidx = torch.cat([q for q, _ in indices]).to(device)

    def gather(name: str) -> Tensor:
        return torch.cat([getattr(t, name)[ti.to(t.labels.device)] for t, (_, ti) in zip(targets, indices)]).to(device)

    onehot = torch.zeros_like(pred.logits, dtype=torch.float32)
    labels = gather("labels")
    onehot[bidx, qidx, labels] = 1.0
    out = {"class": sigmoid_focal_loss(pred.logits.float(), onehot, cfg.focal_alpha, cfg.focal_gamma) / num_boxes}
    if qidx.numel() == 0:
        zero = pred.boxes.sum() * 0.0 + pred.dims.sum() * 0.0 + pred.heading.sum() * 0.0 + pred.depth.sum() * 0.0 \
            + pred.depth_log_std.sum() * 0.0
        for k in TERMS[1:] + (tuple(BRANCH_TERMS) if cfg.depth_branch_weight > 0 else ()):
            out[k] = zero
        return out
    boxes = pred.boxes[bidx, qidx].float()
    tboxes = gather("boxes")
    out["box"] = F.l1_loss(boxes[:, 2:6], tboxes[:, 2:6], reduction="sum") / num_boxes
    out["center"] = F.l1_loss(boxes[:, :2], tboxes[:, :2], reduction="sum") / num_boxes
    _, giou = box_iou_and_giou(cxcylrtb_to_xyxy(boxes), cxcylrtb_to_xyxy(tboxes))
    out["giou"] = (1 - torch.diag(giou)).sum() / num_boxes
    d, s = pred.depth[bidx, qidx].float(), pred.depth_log_std[bidx, qidx].float()
    tdepth = gather("depth")
    out["depth"] = (1.4142 * torch.exp(-s) * (d - tdepth).abs() + s).sum() / num_boxes
    if cfg.depth_branch_weight > 0:
        scale = 1.4142 * torch.exp(-s.detach())
        for name, fld in BRANCH_TERMS.items():
            est = getattr(pred, fld)[bidx, qidx].float()
            out[name] = (scale * (est - tdepth).abs()).sum() / num_boxes
    dims, tdims = pred.dims[bidx, qidx].float(), gather("dims")
    rel = (dims - tdims).abs() / tdims.clamp(min=1e-3)
    with torch.no_grad():  # MonoDETR dim_aware_loss.py: keep the plain L1's magnitude
        comp = (dims - tdims).abs().mean() / rel.mean().clamp(min=1e-9)
    out["dims"] = (rel * comp).sum() / num_boxes
    heading = pred.heading[bidx, qidx].float()
    tbin, tres = gather("heading_bin"), gather("heading_res")
    ce = F.cross_entropy(heading[:, :num_heading_bins], tbin, reduction="sum")
    res = torch.gather(heading[:, num_heading_bins:], 1, tbin.unsqueeze(1)).squeeze(1)
    out["heading"] = (ce + F.l1_loss(res, tres, reduction="sum")) / num_boxes
    return out


class SetCriterion:
    """Matches, then sums the weighted terms over the final and the auxiliary decoder layers."""

    def __init__(self, *, loss: LossConfig, matcher: MatcherConfig, depth_bins: DepthBins,
                 num_heading_bins: int) -> None:
        self.cfg = loss
        self.matcher = matcher
        self.bins = depth_bins
        self.num_heading_bins = num_heading_bins
        self.weights = {"class": loss.class_weight, "box": loss.box_weight, "giou": loss.giou_weight,
                        "center": loss.center_weight, "depth": loss.depth_weight, "dims": loss.dims_weight,
                        "heading": loss.heading_weight,
                        **{k: loss.depth_branch_weight for k in BRANCH_TERMS}}

    def match(self, pred: LayerPrediction, targets: list[EncodedBoxes], groups: int):
        """Hungarian (query, target) indices per image of one layer's predictions (the loss's matching)."""
        m = self.matcher
        return hungarian_match(logits=pred.logits.detach(), boxes=pred.boxes.detach(), targets=targets,
                               groups=groups, cost_class=m.cost_class, cost_box=m.cost_box, cost_giou=m.cost_giou,
                               cost_center=m.cost_center, focal_alpha=self.cfg.focal_alpha)

    def __call__(self, outputs: MonoDETROutput, targets: list[EncodedBoxes], image_height: int) -> LossOutput:
        device = outputs.final.logits.device
        targets = [t.to(device) for t in targets]
        n = float(sum(len(t) for t in targets) * outputs.groups)
        if dist.is_available() and dist.is_initialized():  # average the box count over DDP ranks
            nt = torch.tensor([n], device=device)
            dist.all_reduce(nt)
            n = nt.item() / dist.get_world_size()
        num_boxes = max(n, 1.0)
        unweighted: dict[str, Tensor] = {}
        layers = [("", outputs.final)]
        if self.cfg.aux_loss:
            layers += [(f"aux{i}/", p) for i, p in enumerate(outputs.aux)]
        for prefix, pred in layers:
            idx = self.match(pred, targets, outputs.groups)
            for k, v in _layer_losses(pred, targets, idx, num_boxes, self.cfg, self.num_heading_bins).items():
                unweighted[prefix + k] = v
        unweighted["depth_map"] = depth_map_loss(outputs.depth_logits, targets, self.bins, image_height, self.cfg)
        terms = {}
        for k, v in unweighted.items():
            base = k.split("/")[-1]
            w = self.cfg.depth_map_weight if base == "depth_map" else self.weights[base]
            terms[k] = w * v
        return LossOutput(terms=terms, unweighted=unweighted, total=sum(terms.values()))
