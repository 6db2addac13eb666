"""Depth diagnostics: the error of each depth estimate on the queries matched to ground truth.

The final depth is the mean of three estimates (direct, geometric, depth map at the centre); a
mean that looks right can be the small difference of two large errors (issue 17: direct 2.5 m,
map 34.1 m, mean 18.0 m over cars at 16.8 m). These numbers show each estimate apart.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .box_coder import EncodedBoxes
from .model import LayerPrediction

BRANCHES = {"mean": "depth", "direct": "depth_direct", "geo": "depth_geo", "map": "depth_map"}
"""Diagnostic name -> the LayerPrediction field holding that estimate (metres)."""


@torch.no_grad()
def matched_depth_errors(pred: LayerPrediction, targets: list[EncodedBoxes],
                         indices: list[tuple[Tensor, Tensor]]) -> dict[str, Tensor]:
    """Signed depth error (estimate - target, metres) of every matched (query, target) pair, per
    branch (keys of :data:`BRANCHES`), each (N,) on the CPU; ``indices`` as the matcher returns
    them (query indices, target indices) per image."""
    out: dict[str, list[Tensor]] = {k: [] for k in BRANCHES}
    for b, (q, t) in enumerate(indices):
        if len(q) == 0:
            continue
        true = targets[b].depth[t.to(targets[b].depth.device)].float().cpu()
        for name, fld in BRANCHES.items():
            out[name].append(getattr(pred, fld)[b, q.to(pred.depth.device)].float().cpu() - true)
    return {k: torch.cat(v) if v else torch.zeros(0) for k, v in out.items()}


def summarise_depth_errors(errors: dict[str, list[Tensor]]) -> dict[str, float]:
    """``depth_bias/<branch>`` (mean signed error), ``depth_mae/<branch>`` (mean absolute error),
    metres, and ``depth_n`` (matched pairs); empty input gives n = 0 and no bias / MAE keys."""
    out: dict[str, float] = {}
    for name, parts in errors.items():
        e = torch.cat(parts) if parts else torch.zeros(0)
        out["depth_n"] = float(e.numel())
        if e.numel():
            out[f"depth_bias/{name}"] = float(e.mean())
            out[f"depth_mae/{name}"] = float(e.abs().mean())
    return out
