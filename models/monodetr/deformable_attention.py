"""Multi-scale deformable attention (Deformable DETR), in pure PyTorch with an optional fused kernel.

The sampling is ``torch.nn.functional.grid_sample`` per level, so it runs on any device. If the
compiled Deformable-DETR extension ``MultiScaleDeformableAttention`` is importable *and* the
tensors are on CUDA, the fused kernel is used instead (same maths; a GPU test checks they agree).
Nothing here builds CUDA code.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

try:  # the extension built by Deformable DETR's ops/setup.py; optional
    import MultiScaleDeformableAttention as _MSDA  # type: ignore[import-not-found]
except Exception:  # noqa: BLE001 - any import failure means "not available"
    _MSDA = None


def cuda_kernel_available() -> bool:
    """True when the fused kernel is importable and a CUDA device exists."""
    return _MSDA is not None and torch.cuda.is_available()


def ms_deform_attn_pytorch(value: Tensor, spatial_shapes: list[tuple[int, int]], sampling_locations: Tensor,
                           attention_weights: Tensor) -> Tensor:
    """Reference multi-scale deformable attention core.

    value (B, S, M, D): S = sum_l H_l W_l flattened keys (level-major, row-major), M heads, D = C / M.
    spatial_shapes: [(H_l, W_l)] per level.
    sampling_locations (B, Q, M, L, P, 2): (x, y) in [0, 1] of each level's map, x right, y down,
    0 and 1 the outer edges of the map (``align_corners=False``); outside samples read zeros.
    attention_weights (B, Q, M, L, P), softmax-normalised over (L, P).
    Returns (B, Q, M * D).
    """
    B, _, M, D = value.shape
    _, Q, _, L, P, _ = sampling_locations.shape
    sizes = [h * w for h, w in spatial_shapes]
    grids = 2 * sampling_locations - 1
    sampled = []
    for lvl, (v, (h, w)) in enumerate(zip(value.split(sizes, dim=1), spatial_shapes)):
        v = v.permute(0, 2, 3, 1).reshape(B * M, D, h, w)
        g = grids[:, :, :, lvl].transpose(1, 2).reshape(B * M, Q, P, 2)
        sampled.append(F.grid_sample(v, g, mode="bilinear", padding_mode="zeros", align_corners=False))
    stacked = torch.stack(sampled, dim=-2).flatten(-2)  # (B*M, D, Q, L*P)
    weights = attention_weights.transpose(1, 2).reshape(B * M, 1, Q, L * P)
    out = (stacked * weights).sum(-1).view(B, M * D, Q)
    return out.transpose(1, 2).contiguous()


class _FusedMSDA(torch.autograd.Function):
    """Autograd wrapper of the compiled kernel (signature of Deformable DETR's extension)."""

    @staticmethod
    def forward(ctx, value, shapes, level_start, loc, attn, im2col_step):  # type: ignore[override]
        ctx.im2col_step = im2col_step
        out = _MSDA.ms_deform_attn_forward(value, shapes, level_start, loc, attn, im2col_step)
        ctx.save_for_backward(value, shapes, level_start, loc, attn)
        return out

    @staticmethod
    def backward(ctx, grad_out):  # type: ignore[override]
        value, shapes, level_start, loc, attn = ctx.saved_tensors
        gv, gl, ga = _MSDA.ms_deform_attn_backward(value, shapes, level_start, loc, attn,
                                                   grad_out.contiguous(), ctx.im2col_step)
        return gv, None, None, gl, ga, None


def ms_deform_attn_fused(value: Tensor, spatial_shapes: list[tuple[int, int]], sampling_locations: Tensor,
                         attention_weights: Tensor) -> Tensor:
    """Same contract as :func:`ms_deform_attn_pytorch`, through the compiled CUDA kernel."""
    if not cuda_kernel_available():
        raise RuntimeError("the MultiScaleDeformableAttention CUDA extension is not available")
    shapes = torch.as_tensor(spatial_shapes, dtype=torch.long, device=value.device)
    level_start = torch.cat([shapes.new_zeros(1), (shapes[:, 0] * shapes[:, 1]).cumsum(0)[:-1]])
    return _FusedMSDA.apply(value.contiguous(), shapes, level_start, sampling_locations.contiguous(),
                            attention_weights.contiguous(), 64)


class MSDeformAttn(nn.Module):
    """Multi-scale deformable attention module (n_levels x n_points samples per head and query).

    Reference points are either (x, y) in [0, 1] (offsets are in pixels of each level, divided by
    the level's (W, H)) or a 6-vector CENTER3D_LRTB box (MonoDETR's decoder after box refinement:
    offsets / n_points scaled by the half-width (l + r) / 2 and half-height (t + b) / 2).
    """

    def __init__(self, *, d_model: int, n_levels: int, n_heads: int, n_points: int,
                 use_cuda_kernel: bool = True) -> None:
        super().__init__()
        if d_model % n_heads:
            raise ValueError(f"d_model {d_model} not divisible by n_heads {n_heads}")
        self.d_model, self.n_levels, self.n_heads, self.n_points = d_model, n_levels, n_heads, n_points
        self.use_cuda_kernel = use_cuda_kernel
        self.sampling_offsets = nn.Linear(d_model, n_heads * n_levels * n_points * 2)
        self.attention_weights = nn.Linear(d_model, n_heads * n_levels * n_points)
        self.value_proj = nn.Linear(d_model, d_model)
        self.output_proj = nn.Linear(d_model, d_model)
        self._reset_parameters()

    def _reset_parameters(self) -> None:
        # Deformable DETR init: offsets start on rings pointing in n_heads directions, 1..P pixels out.
        nn.init.zeros_(self.sampling_offsets.weight)
        thetas = torch.arange(self.n_heads, dtype=torch.float32) * (2.0 * math.pi / self.n_heads)
        grid = torch.stack([thetas.cos(), thetas.sin()], -1)
        grid = (grid / grid.abs().max(-1, keepdim=True)[0]).view(self.n_heads, 1, 1, 2)
        grid = grid.repeat(1, self.n_levels, self.n_points, 1)
        for i in range(self.n_points):
            grid[:, :, i, :] *= i + 1
        with torch.no_grad():
            self.sampling_offsets.bias.copy_(grid.view(-1))
        nn.init.zeros_(self.attention_weights.weight)
        nn.init.zeros_(self.attention_weights.bias)
        nn.init.xavier_uniform_(self.value_proj.weight)
        nn.init.zeros_(self.value_proj.bias)
        nn.init.xavier_uniform_(self.output_proj.weight)
        nn.init.zeros_(self.output_proj.bias)

    def forward(self, query: Tensor, reference_points: Tensor, value_in: Tensor,
                spatial_shapes: list[tuple[int, int]]) -> Tensor:
        """query (B, Q, C); reference_points (B, Q, L, 2) or (B, Q, L, 6); value_in (B, S, C) -> (B, Q, C)."""
        B, Q, _ = query.shape
        S = value_in.shape[1]
        M, L, P = self.n_heads, self.n_levels, self.n_points
        value = self.value_proj(value_in).view(B, S, M, self.d_model // M)
        offsets = self.sampling_offsets(query).view(B, Q, M, L, P, 2)
        weights = self.attention_weights(query).view(B, Q, M, L * P).softmax(-1).view(B, Q, M, L, P)
        if reference_points.shape[-1] == 2:
            norm = torch.tensor([[w, h] for h, w in spatial_shapes], dtype=query.dtype, device=query.device)
            loc = reference_points[:, :, None, :, None, :] + offsets / norm[None, None, None, :, None, :]
        elif reference_points.shape[-1] == 6:
            ref = reference_points[:, :, None, :, None, :]
            half = torch.stack([ref[..., 2] + ref[..., 3], ref[..., 4] + ref[..., 5]], dim=-1) * 0.5
            loc = ref[..., :2] + offsets / P * half
        else:
            raise ValueError(f"reference_points last dim must be 2 or 6, got {reference_points.shape[-1]}")
        if self.use_cuda_kernel and value.is_cuda and cuda_kernel_available():
            out = ms_deform_attn_fused(value, spatial_shapes, loc, weights)
        else:
            out = ms_deform_attn_pytorch(value, spatial_shapes, loc, weights)
        return self.output_proj(out)
