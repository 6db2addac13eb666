"""Depth-guided transformer: deformable encoder, and a decoder whose layers attend to depth first.

Decoder layer order after MonoDETR ``depthaware_transformer.py``: depth cross-attention (queries
-> depth embeddings), self-attention (within each Group-DETR group), deformable cross-attention
(queries -> the multi-scale visual memory around the reference box), FFN; post-norm throughout.
Iterative box refinement: each layer's box head refines the reference, detached between layers.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from .deformable_attention import MSDeformAttn


def inverse_sigmoid(x: Tensor, eps: float = 1e-5) -> Tensor:
    x = x.clamp(0, 1)
    return torch.log(x.clamp(min=eps) / (1 - x).clamp(min=eps))


def _ffn(d_model: int, dim_feedforward: int, dropout: float) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_model, dim_feedforward), nn.ReLU(), nn.Dropout(dropout),
                         nn.Linear(dim_feedforward, d_model), nn.Dropout(dropout))


class DeformableEncoderLayer(nn.Module):
    def __init__(self, *, d_model: int, nheads: int, n_levels: int, n_points: int, dim_feedforward: int,
                 dropout: float, use_cuda_kernel: bool) -> None:
        super().__init__()
        self.attn = MSDeformAttn(d_model=d_model, n_levels=n_levels, n_heads=nheads, n_points=n_points,
                                 use_cuda_kernel=use_cuda_kernel)
        self.drop = nn.Dropout(dropout)
        self.norm1 = nn.LayerNorm(d_model)
        self.ffn = _ffn(d_model, dim_feedforward, dropout)
        self.norm2 = nn.LayerNorm(d_model)

    def forward(self, src: Tensor, pos: Tensor, ref: Tensor, shapes: list[tuple[int, int]]) -> Tensor:
        src = self.norm1(src + self.drop(self.attn(src + pos, ref, src, shapes)))
        return self.norm2(src + self.ffn(src))


class DepthAwareDecoderLayer(nn.Module):
    def __init__(self, *, d_model: int, nheads: int, n_levels: int, n_points: int, dim_feedforward: int,
                 dropout: float, use_cuda_kernel: bool) -> None:
        super().__init__()
        self.depth_attn = nn.MultiheadAttention(d_model, nheads, dropout=dropout, batch_first=True)
        self.norm_depth = nn.LayerNorm(d_model)
        self.self_attn = nn.MultiheadAttention(d_model, nheads, dropout=dropout, batch_first=True)
        self.norm_self = nn.LayerNorm(d_model)
        self.cross_attn = MSDeformAttn(d_model=d_model, n_levels=n_levels, n_heads=nheads, n_points=n_points,
                                       use_cuda_kernel=use_cuda_kernel)
        self.norm_cross = nn.LayerNorm(d_model)
        self.ffn = _ffn(d_model, dim_feedforward, dropout)
        self.norm_ffn = nn.LayerNorm(d_model)
        self.drop = nn.Dropout(dropout)

    def forward(self, tgt: Tensor, query_pos: Tensor, ref: Tensor, memory: Tensor, shapes: list[tuple[int, int]],
                depth_embed: Tensor, groups: int) -> Tensor:
        tgt = self.norm_depth(tgt + self.drop(self.depth_attn(tgt, depth_embed, depth_embed, need_weights=False)[0]))
        # Group-DETR: queries attend only within their group (groups folded into the batch).
        B, Q, C = tgt.shape
        q = (tgt + query_pos).reshape(B * groups, Q // groups, C)
        v = tgt.reshape(B * groups, Q // groups, C)
        sa = self.self_attn(q, q, v, need_weights=False)[0].reshape(B, Q, C)
        tgt = self.norm_self(tgt + self.drop(sa))
        tgt = self.norm_cross(tgt + self.drop(self.cross_attn(tgt + query_pos, ref, memory, shapes)))
        return self.norm_ffn(tgt + self.ffn(tgt))


@dataclass
class DecoderOutput:
    """hidden (n_layers, B, Q, C) per-layer query states; boxes (n_layers, B, Q, 6): each layer's
    refined box, BoxEncoding.CENTER3D_LRTB normalised (gradients flow into that layer's box head;
    the next layer sees it detached as its reference)."""

    hidden: Tensor
    boxes: Tensor


def _level_reference_points(shapes: list[tuple[int, int]], batch: int, device: torch.device,
                            dtype: torch.dtype) -> Tensor:
    """Encoder reference points: every pixel centre of every level in [0, 1], (B, S, L, 2)."""
    pts = []
    for h, w in shapes:
        ys, xs = torch.meshgrid(torch.arange(h, device=device, dtype=dtype) + 0.5,
                                torch.arange(w, device=device, dtype=dtype) + 0.5, indexing="ij")
        pts.append(torch.stack([xs.reshape(-1) / w, ys.reshape(-1) / h], -1))
    ref = torch.cat(pts, 0)[None, :, None, :]
    return ref.expand(batch, -1, len(shapes), -1)


class DepthAwareTransformer(nn.Module):
    """Encoder + depth-aware decoder. Box heads for refinement are attached by the model (``box_heads``)."""

    def __init__(self, *, d_model: int, nheads: int, enc_layers: int, dec_layers: int, dim_feedforward: int,
                 dropout: float, n_levels: int, enc_n_points: int, dec_n_points: int,
                 use_cuda_kernel: bool) -> None:
        super().__init__()
        common = dict(d_model=d_model, nheads=nheads, n_levels=n_levels, dim_feedforward=dim_feedforward,
                      dropout=dropout, use_cuda_kernel=use_cuda_kernel)
        self.encoder = nn.ModuleList(DeformableEncoderLayer(n_points=enc_n_points, **common)
                                     for _ in range(enc_layers))
        self.decoder = nn.ModuleList(DepthAwareDecoderLayer(n_points=dec_n_points, **common)
                                     for _ in range(dec_layers))
        self.level_embed = nn.Parameter(torch.empty(n_levels, d_model))
        self.reference_points = nn.Linear(d_model, 2)
        nn.init.normal_(self.level_embed)
        nn.init.xavier_uniform_(self.reference_points.weight, gain=1.0)
        nn.init.zeros_(self.reference_points.bias)
        self.box_heads: nn.ModuleList | None = None

    def encode(self, srcs: list[Tensor], pos: list[Tensor]) -> tuple[Tensor, list[tuple[int, int]]]:
        """Flatten the levels and run the encoder -> memory (B, S, C) and the levels' (H, W)."""
        shapes = [(s.shape[-2], s.shape[-1]) for s in srcs]
        src = torch.cat([s.flatten(2).transpose(1, 2) for s in srcs], 1)
        p = torch.cat([pe.flatten(2).transpose(1, 2) + self.level_embed[i].view(1, 1, -1) for i, pe in enumerate(pos)], 1)
        ref = _level_reference_points(shapes, src.shape[0], src.device, src.dtype)
        for layer in self.encoder:
            src = layer(src, p, ref, shapes)
        return src, shapes

    def decode(self, memory: Tensor, shapes: list[tuple[int, int]], query_embed: Tensor, depth_embed: Tensor,
               groups: int) -> DecoderOutput:
        """query_embed (Q, 2C): positional half then content half (Deformable DETR's split)."""
        if self.box_heads is None:
            raise RuntimeError("DepthAwareTransformer.box_heads must be set by the model before decoding")
        B = memory.shape[0]
        C = memory.shape[-1]
        query_pos, tgt = query_embed.split(C, dim=1)
        query_pos = query_pos.unsqueeze(0).expand(B, -1, -1)
        tgt = tgt.unsqueeze(0).expand(B, -1, -1)
        ref = self.reference_points(query_pos).sigmoid()
        L = len(shapes)
        hidden, boxes = [], []
        for i, layer in enumerate(self.decoder):
            tgt = layer(tgt, query_pos, ref[:, :, None, :].expand(-1, -1, L, -1), memory, shapes, depth_embed, groups)
            hidden.append(tgt)
            delta = self.box_heads[i](tgt)
            if ref.shape[-1] == 6:
                new = delta + inverse_sigmoid(ref)
            else:
                new = torch.cat([delta[..., :2] + inverse_sigmoid(ref), delta[..., 2:]], dim=-1)
            box = new.sigmoid()
            boxes.append(box)
            ref = box.detach()
        return DecoderOutput(hidden=torch.stack(hidden), boxes=torch.stack(boxes))
