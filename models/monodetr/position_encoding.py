"""Sine position encoding of a feature map (DETR / Deformable DETR style)."""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn


class SinePositionEncoding(nn.Module):
    """Fixed 2D sine-cosine encoding, ``d_model`` channels (half for y, half for x).

    Positions are the pixel centres normalised to (0, 2pi] along each axis, temperature 10000
    (Deformable DETR ``position_encoding.py`` with ``normalize=True``; MonoDETR uses it as is).
    Batches here are never padded, so no mask is needed.
    """

    def __init__(self, *, d_model: int, temperature: float = 10000.0) -> None:
        super().__init__()
        if d_model % 2:
            raise ValueError(f"d_model must be even, got {d_model}")
        self.num_feats = d_model // 2
        self.temperature = temperature

    def forward(self, x: Tensor) -> Tensor:
        """x (B, C, H, W) -> (B, d_model, H, W) encoding (same dtype and device)."""
        B, _, H, W = x.shape
        eps, scale = 1e-6, 2 * math.pi
        y = (torch.arange(H, device=x.device, dtype=torch.float32) + 0.5) / (H + eps) * scale
        xx = (torch.arange(W, device=x.device, dtype=torch.float32) + 0.5) / (W + eps) * scale
        dim_t = torch.arange(self.num_feats, device=x.device, dtype=torch.float32)
        dim_t = self.temperature ** (2 * torch.div(dim_t, 2, rounding_mode="floor") / self.num_feats)
        py = y[:, None] / dim_t  # (H, F)
        px = xx[:, None] / dim_t  # (W, F)
        py = torch.stack([py[:, 0::2].sin(), py[:, 1::2].cos()], dim=2).flatten(1)
        px = torch.stack([px[:, 0::2].sin(), px[:, 1::2].cos()], dim=2).flatten(1)
        pos = torch.cat([py[:, None, :].expand(H, W, -1), px[None, :, :].expand(H, W, -1)], dim=-1)
        return pos.permute(2, 0, 1).unsqueeze(0).expand(B, -1, -1, -1).to(x.dtype)
