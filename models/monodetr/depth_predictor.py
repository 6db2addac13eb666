"""Depth predictor: a per-pixel LID depth distribution at stride 16 and depth-aware features.

Structure after MonoDETR ``depth_predictor/depth_predictor.py``: the stride-8 map is downsampled
(3x3 stride-2 conv + GN), the stride-16 map projected (1x1 + GN), the stride-32 map upsampled
(bilinear, then 1x1 + GN); the three are averaged, go through two 3x3 conv + GN + ReLU blocks and
a 1x1 classifier to ``num_bins + 1`` logits. The weighted depth map is the softmax expectation of
the bin values. A one-layer transformer encoder turns the fused map into depth embeddings, to which
a learnt depth positional embedding (one vector per whole metre, linearly interpolated at the
weighted depth) is added.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch.nn.functional as F
from torch import Tensor, nn

from .box_coder import DepthBins


class EncoderLayer(nn.Module):
    """Post-norm transformer encoder layer with the position added to queries and keys."""

    def __init__(self, *, d_model: int, nheads: int, dim_feedforward: int, dropout: float) -> None:
        super().__init__()
        self.attn = nn.MultiheadAttention(d_model, nheads, dropout=dropout, batch_first=True)
        self.norm1 = nn.LayerNorm(d_model)
        self.ffn = nn.Sequential(nn.Linear(d_model, dim_feedforward), nn.ReLU(), nn.Dropout(dropout),
                                 nn.Linear(dim_feedforward, d_model))
        self.norm2 = nn.LayerNorm(d_model)
        self.drop = nn.Dropout(dropout)

    def forward(self, src: Tensor, pos: Tensor) -> Tensor:
        q = src + pos
        src = self.norm1(src + self.drop(self.attn(q, q, src, need_weights=False)[0]))
        return self.norm2(src + self.drop(self.ffn(src)))


@dataclass
class DepthOutput:
    """logits (B, num_bins + 1, H16, W16); weighted_depth (B, H16, W16) metres, the softmax
    expectation over all bins (the out-of-range bin counts as depth_max); in_range_depth
    (B, H16, W16) metres, the expectation over the in-range bins alone (renormalised); depth_embed (B, H16 * W16, C) depth-aware features (keys / values of the decoder's depth
    cross-attention); depth_pos (B, C, H16, W16) the interpolated depth positional embedding."""

    logits: Tensor
    weighted_depth: Tensor
    in_range_depth: Tensor
    depth_embed: Tensor
    depth_pos: Tensor


def _conv_gn(cin: int, cout: int, k: int, stride: int = 1, relu: bool = False) -> nn.Sequential:
    layers: list[nn.Module] = [nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2), nn.GroupNorm(32, cout)]
    if relu:
        layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class DepthPredictor(nn.Module):
    """See the module docstring. Input: the projected stride 8 / 16 / 32 maps and the stride-16 position."""

    def __init__(self, *, d_model: int, bins: DepthBins, nheads: int, dim_feedforward: int, dropout: float,
                 num_layers: int) -> None:
        super().__init__()
        self.bins = bins
        self.downsample = _conv_gn(d_model, d_model, 3, stride=2)
        self.proj = _conv_gn(d_model, d_model, 1)
        self.upsample = _conv_gn(d_model, d_model, 1)
        self.head = nn.Sequential(_conv_gn(d_model, d_model, 3, relu=True), _conv_gn(d_model, d_model, 3, relu=True))
        self.classifier = nn.Conv2d(d_model, bins.num_bins + 1, 1)
        self.encoder = nn.ModuleList(EncoderLayer(d_model=d_model, nheads=nheads, dim_feedforward=dim_feedforward,
                                                  dropout=dropout) for _ in range(num_layers))
        self.depth_pos_embed = nn.Embedding(int(bins.depth_max) + 1, d_model)
        self.register_buffer("bin_values", bins.values(), persistent=False)

    def _interpolate_pos(self, depth: Tensor) -> Tensor:
        """(B, H, W) metres -> (B, C, H, W): linear interpolation between whole-metre embeddings."""
        depth = depth.clamp(0, self.bins.depth_max)
        lo = depth.floor().long().clamp(max=int(self.bins.depth_max))
        hi = (lo + 1).clamp(max=int(self.bins.depth_max))
        frac = (depth - lo.to(depth.dtype)).unsqueeze(-1)
        emb = self.depth_pos_embed(lo) * (1 - frac) + self.depth_pos_embed(hi) * frac
        return emb.permute(0, 3, 1, 2)

    def forward(self, feats: list[Tensor], pos16: Tensor) -> DepthOutput:
        s16 = self.proj(feats[1])
        s32 = self.upsample(F.interpolate(feats[2], size=s16.shape[-2:], mode="bilinear", align_corners=False))
        s8 = self.downsample(feats[0])
        if s8.shape[-2:] != s16.shape[-2:]:
            s8 = F.interpolate(s8, size=s16.shape[-2:], mode="bilinear", align_corners=False)
        x = self.head((s8 + s16 + s32) / 3)
        logits = self.classifier(x)
        probs = logits.softmax(dim=1)
        values = self.bin_values.view(1, -1, 1, 1).to(probs.dtype)
        weighted = (probs * values).sum(1)
        in_range = (logits[:, :-1].softmax(dim=1) * values[:, :-1]).sum(1)
        tokens = x.flatten(2).transpose(1, 2)
        pos = pos16.flatten(2).transpose(1, 2)
        for layer in self.encoder:
            tokens = layer(tokens, pos)
        depth_pos = self._interpolate_pos(weighted)
        embed = tokens + depth_pos.flatten(2).transpose(1, 2)
        return DepthOutput(logits=logits, weighted_depth=weighted, in_range_depth=in_range, depth_embed=embed, depth_pos=depth_pos)
