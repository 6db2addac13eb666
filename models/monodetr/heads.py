"""Per-decoder-layer prediction heads (MonoDETR clones every head once per decoder layer)."""

from __future__ import annotations

import copy
import math

import torch
from torch import Tensor, nn


class MLP(nn.Module):
    """``num_layers`` linear layers with ReLU between them."""

    def __init__(self, *, d_in: int, d_hidden: int, d_out: int, num_layers: int) -> None:
        super().__init__()
        dims = [d_in] + [d_hidden] * (num_layers - 1) + [d_out]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))

    def forward(self, x: Tensor) -> Tensor:
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < len(self.layers) - 1:
                x = torch.relu(x)
        return x


class LayerHeads(nn.Module):
    """The heads of one decoder layer.

    class: linear, bias at the focal prior p = 0.01 (-log((1 - p) / p)); box: 3-layer MLP -> 6
    (refinement delta, CENTER3D_LRTB logits); dims: 2-layer MLP -> (h, w, l) metres, the last
    bias set to ``dims_prior`` so training starts from a typical size; heading: 2-layer MLP ->
    2 * num_heading_bins; depth: 2-layer MLP -> (direct-depth logit, log-std), the logit's bias at
    -ln(``direct_depth_prior``) when one is given (the direct depth is 1 / sigmoid(logit) - 1).
    Sizes and the dims prior follow MonoDETR ``monodetr.py``.
    """

    def __init__(self, *, d_model: int, num_classes: int, num_heading_bins: int,
                 dims_prior: tuple[float, float, float], direct_depth_prior: float | None = None) -> None:
        super().__init__()
        self.cls = nn.Linear(d_model, num_classes)
        nn.init.constant_(self.cls.bias, -math.log((1 - 0.01) / 0.01))
        self.box = MLP(d_in=d_model, d_hidden=d_model, d_out=6, num_layers=3)
        self.dims = MLP(d_in=d_model, d_hidden=d_model, d_out=3, num_layers=2)
        with torch.no_grad():
            self.dims.layers[-1].weight.mul_(0.1)
            self.dims.layers[-1].bias.copy_(torch.tensor(dims_prior))
        self.heading = MLP(d_in=d_model, d_hidden=d_model, d_out=2 * num_heading_bins, num_layers=2)
        self.depth = MLP(d_in=d_model, d_hidden=d_model, d_out=2, num_layers=2)
        if direct_depth_prior is not None:
            with torch.no_grad():
                self.depth.layers[-1].bias[0] = -math.log(direct_depth_prior)


def make_layer_heads(*, n_layers: int, d_model: int, num_classes: int, num_heading_bins: int,
                     dims_prior: tuple[float, float, float], direct_depth_prior: float | None = None,
                     initial_box: tuple[float, float] | None = None) -> nn.ModuleList:
    """``n_layers`` independent copies; the first box head's (l, r, t, b) bias is -2 (official), or
    logit(w / 2) for l, r and logit(h / 2) for t, b with ``initial_box`` = (w, h) fractions of the
    image (the later layers refine these as deltas, so only the first layer's bias sets the size)."""
    base = LayerHeads(d_model=d_model, num_classes=num_classes, num_heading_bins=num_heading_bins,
                      dims_prior=dims_prior, direct_depth_prior=direct_depth_prior)
    heads = nn.ModuleList(copy.deepcopy(base) for _ in range(n_layers))
    with torch.no_grad():
        if initial_box is None:
            heads[0].box.layers[-1].bias[2:] = -2.0
        else:
            half = torch.tensor([initial_box[0], initial_box[0], initial_box[1], initial_box[1]]) / 2
            heads[0].box.layers[-1].bias[2:] = torch.logit(half)
    return heads
