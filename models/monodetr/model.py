"""The MonoDETR-style detector: backbone -> depth predictor + deformable encoder -> depth-aware decoder -> heads."""

from __future__ import annotations

from dataclasses import dataclass

import torch.nn.functional as F
from torch import Tensor, nn

from .backbone import Backbone, InputProjection
from .box_coder import DepthBins, HeadingCoder
from .config import MonoDETRConfig
from .depth_predictor import DepthPredictor
from .heads import make_layer_heads
from .position_encoding import SinePositionEncoding
from .transformer import DepthAwareTransformer


@dataclass
class LayerPrediction:
    """Predictions of one decoder layer, Q queries per image.

    logits (B, Q, K) class logits (sigmoid / focal, no background class);
    boxes (B, Q, 6) BoxEncoding.CENTER3D_LRTB normalised by the network image (W, H);
    dims (B, Q, 3) metres (h, w, l); heading (B, Q, 2 * bins) HeadingCoder logits then residuals
    of alpha; depth (B, Q) metres of the 3D centre: mean of the direct, geometric and depth-map
    estimates; depth_log_std (B, Q) its Laplacian log-scale (the uncertainty); depth_direct,
    depth_geo, depth_map (B, Q) metres: the three estimates themselves (for their own losses and
    for diagnostics).
    """

    logits: Tensor
    boxes: Tensor
    dims: Tensor
    heading: Tensor
    depth: Tensor
    depth_log_std: Tensor
    depth_direct: Tensor
    depth_geo: Tensor
    depth_map: Tensor

    def select_queries(self, n: int) -> LayerPrediction:
        """The first ``n`` queries (group 0), e.g. for inference."""
        return LayerPrediction(**{k: v[:, :n] for k, v in self.__dict__.items()})


@dataclass
class MonoDETROutput:
    """final: the last decoder layer; aux: the earlier layers (first to second-last);
    depth_logits (B, bins + 1, H16, W16); weighted_depth (B, H16, W16) metres; groups: the
    number of Group-DETR query groups in these predictions (Q = groups * num_queries)."""

    final: LayerPrediction
    aux: list[LayerPrediction]
    depth_logits: Tensor
    weighted_depth: Tensor
    groups: int


def fuse_depth(direct: Tensor, geo: Tensor, depth_map: Tensor, fusion: str) -> Tensor:
    """The final depth (metres) from the three estimates (:class:`DepthConfig` ``fusion``)."""
    if fusion == "direct_geo_map":
        return (direct + geo + depth_map) / 3
    if fusion == "direct_map":
        return (direct + depth_map) / 2
    raise ValueError(f"unknown depth fusion {fusion!r}")


def sample_at_centres(depth_map: Tensor, centres: Tensor, *, align_corners: bool) -> Tensor:
    """Bilinear read of a (B, H, W) map (metres) at (B, Q, 2) centres given as (u, v) fractions of
    the image (BoxEncoding.CENTER3D_LRTB's cx, cy) -> (B, Q). ``align_corners``: see
    :class:`monodetr.config.DepthConfig` (False: fraction x reads map pixel x * W - 0.5, the
    pixel-area convention; True: the official call's, x reads x * (W - 1)). Outside the map the
    border pixels are read."""
    grid = (centres * 2 - 1).unsqueeze(2)
    return F.grid_sample(depth_map.unsqueeze(1), grid, mode="bilinear", align_corners=align_corners,
                         padding_mode="border").squeeze(1).squeeze(-1)


class MonoDETR(nn.Module):
    """See the package docstring. Build with :func:`build_model` (or keyword arguments)."""

    def __init__(self, *, config: MonoDETRConfig) -> None:
        super().__init__()
        c = config
        self.config = c
        self.heading_coder = HeadingCoder(num_bins=c.num_heading_bins)
        self.depth_bins = DepthBins(num_bins=c.depth.num_bins, depth_min=c.depth.depth_min,
                                    depth_max=c.depth.depth_max)
        b = c.backbone
        self.backbone = Backbone(name=b.name, pretrained_path=b.pretrained_path, norm=b.norm,
                                 freeze_stem=b.freeze_stem)
        self.input_proj = InputProjection(in_channels=self.backbone.channels, d_model=c.d_model)
        self.position = SinePositionEncoding(d_model=c.d_model)
        self.depth_predictor = DepthPredictor(d_model=c.d_model, bins=self.depth_bins, nheads=c.nheads,
                                              dim_feedforward=c.dim_feedforward, dropout=c.dropout,
                                              num_layers=c.depth_encoder_layers)
        self.transformer = DepthAwareTransformer(
            d_model=c.d_model, nheads=c.nheads, enc_layers=c.enc_layers, dec_layers=c.dec_layers,
            dim_feedforward=c.dim_feedforward, dropout=c.dropout, n_levels=c.num_feature_levels,
            enc_n_points=c.enc_n_points, dec_n_points=c.dec_n_points, use_cuda_kernel=c.use_cuda_kernel)
        self.query_embed = nn.Embedding(c.num_queries * c.group_num, 2 * c.d_model)
        self.heads = make_layer_heads(n_layers=c.dec_layers, d_model=c.d_model, num_classes=c.num_classes,
                                      num_heading_bins=c.num_heading_bins, dims_prior=c.dims_prior,
                                      direct_depth_prior=c.direct_depth_prior, initial_box=c.initial_box)
        self.transformer.box_heads = nn.ModuleList(h.box for h in self.heads)

    def forward(self, images: Tensor, P2: Tensor) -> MonoDETROutput:
        """images (B, 3, H, W) ImageNet-normalised RGB; P2 (B, 3, 4) projection of *this* image.

        H and W must be multiples of 32 (so stride 16 maps align). Group-DETR: all
        ``group_num`` query groups in training mode, one group in eval mode.
        """
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"images must be (B, 3, H, W), got {tuple(images.shape)}")
        if P2.shape != (images.shape[0], 3, 4):
            raise ValueError(f"P2 must be (B, 3, 4) = ({images.shape[0]}, 3, 4), got {tuple(P2.shape)}")
        H, W = images.shape[-2:]
        if H % 32 or W % 32:
            raise ValueError(f"image height and width must be multiples of 32, got {H}x{W}")
        c = self.config
        groups = c.group_num if self.training else 1
        srcs = self.input_proj(self.backbone(images))
        pos = [self.position(s) for s in srcs]
        depth = self.depth_predictor(srcs[:3], pos[1])
        memory, shapes = self.transformer.encode(srcs, pos)
        query = self.query_embed.weight[: c.num_queries * groups]
        dec = self.transformer.decode(memory, shapes, query, depth.depth_embed, groups)

        fv = P2[:, 1, 1].unsqueeze(1)
        sampled = depth.in_range_depth if c.depth.sample_in_range else depth.weighted_depth
        layers = []
        for i, heads in enumerate(self.heads):
            hs = dec.hidden[i]
            boxes = dec.boxes[i]
            dims = heads.dims(hs)
            # Geometric depth: h * f / (2D box height in pixels) (MonoDETR monodetr.py 'depth_geo';
            # it uses P2[0, 0], equal to P2[1, 1] on KITTI; fv is the right one for a height).
            height_px = ((boxes[..., 4] + boxes[..., 5]) * H).clamp(min=1.0)
            depth_geo = dims[..., 0] / height_px * fv
            raw = heads.depth(hs)
            depth_direct = 1.0 / (raw[..., 0].sigmoid() + 1e-6) - 1.0
            depth_map = sample_at_centres(sampled, boxes[..., :2].detach(), align_corners=c.depth.align_corners)
            layers.append(LayerPrediction(
                logits=heads.cls(hs), boxes=boxes, dims=dims, heading=heads.heading(hs),
                depth=fuse_depth(depth_direct, depth_geo, depth_map, c.depth.fusion), depth_log_std=raw[..., 1],
                depth_direct=depth_direct, depth_geo=depth_geo, depth_map=depth_map))
        return MonoDETROutput(final=layers[-1], aux=layers[:-1], depth_logits=depth.logits,
                              weighted_depth=depth.weighted_depth, groups=groups)


def build_model(config: MonoDETRConfig) -> MonoDETR:
    """The one place that turns a config into modules."""
    return MonoDETR(config=config)


def count_parameters(model: nn.Module) -> dict[str, int]:
    """Parameter counts: total, trainable and per top-level child."""
    out = {"total": sum(p.numel() for p in model.parameters()),
           "trainable": sum(p.numel() for p in model.parameters() if p.requires_grad)}
    for name, child in model.named_children():
        out[name] = sum(p.numel() for p in child.parameters())
    return out


__all__ = ["LayerPrediction", "MonoDETR", "MonoDETROutput", "build_model", "count_parameters", "sample_at_centres"]
