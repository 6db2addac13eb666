"""The grid_sample deformable attention against a plain per-sample loop (and the fused kernel on GPU)."""

from __future__ import annotations

import math

import pytest
import torch
from monodetr.deformable_attention import cuda_kernel_available, ms_deform_attn_fused, ms_deform_attn_pytorch


def reference_loop(value, shapes, loc, attn):
    """Bilinear sampling written out: location (x, y) in [0, 1] of a map W x H sits at pixel
    coordinates (x W - 0.5, y H - 0.5) (pixel centres at integers); out-of-map neighbours read 0."""
    B, S, M, D = value.shape
    _, Q, _, L, P, _ = loc.shape
    out = torch.zeros(B, Q, M, D, dtype=value.dtype)
    starts = [0]
    for h, w in shapes:
        starts.append(starts[-1] + h * w)
    for b in range(B):
        for q in range(Q):
            for m in range(M):
                for lvl, (h, w) in enumerate(shapes):
                    v = value[b, starts[lvl]:starts[lvl + 1], m].view(h, w, D)
                    for p in range(P):
                        x = loc[b, q, m, lvl, p, 0].item() * w - 0.5
                        y = loc[b, q, m, lvl, p, 1].item() * h - 0.5
                        x0, y0 = math.floor(x), math.floor(y)
                        acc = torch.zeros(D, dtype=value.dtype)
                        for yy, wy in ((y0, 1 - (y - y0)), (y0 + 1, y - y0)):
                            for xx, wx in ((x0, 1 - (x - x0)), (x0 + 1, x - x0)):
                                if 0 <= xx < w and 0 <= yy < h:
                                    acc += wx * wy * v[yy, xx]
                        out[b, q, m] += attn[b, q, m, lvl, p] * acc
    return out.view(B, Q, M * D)


def _inputs(seed, device="cpu", dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    shapes = [(6, 8), (3, 4), (2, 2), (1, 1)]
    B, Q, M, D, P = 2, 3, 2, 4, 4
    S = sum(h * w for h, w in shapes)
    value = torch.randn(B, S, M, D, generator=g, dtype=dtype)
    loc = torch.rand(B, Q, M, len(shapes), P, 2, generator=g, dtype=dtype) * 1.2 - 0.1  # some outside the map
    attn = torch.rand(B, Q, M, len(shapes), P, generator=g, dtype=dtype)
    attn = attn / attn.sum((-1, -2), keepdim=True)
    return [t.to(device) for t in (value, loc, attn)], shapes


@pytest.mark.parametrize("seed", [0, 1])
def test_pytorch_path_matches_reference_loop(seed):
    (value, loc, attn), shapes = _inputs(seed)
    fast = ms_deform_attn_pytorch(value, shapes, loc, attn)
    slow = reference_loop(value, shapes, loc, attn)
    torch.testing.assert_close(fast, slow, rtol=1e-9, atol=1e-9)


def test_pytorch_path_gradients_finite():
    (value, loc, attn), shapes = _inputs(2)
    for t in (value, loc, attn):
        t.requires_grad_(True)
    ms_deform_attn_pytorch(value, shapes, loc, attn).sum().backward()
    assert all(torch.isfinite(t.grad).all() for t in (value, loc, attn))


@pytest.mark.gpu
@pytest.mark.skipif(not cuda_kernel_available(), reason="needs CUDA and the MultiScaleDeformableAttention extension")
def test_fused_kernel_matches_pytorch_path():
    (value, loc, attn), shapes = _inputs(3, device="cuda", dtype=torch.float32)
    loc = loc.clamp(0, 1)
    torch.testing.assert_close(ms_deform_attn_fused(value, shapes, loc, attn),
                               ms_deform_attn_pytorch(value, shapes, loc, attn), rtol=1e-4, atol=1e-5)
