"""The Hungarian matcher against brute force over all assignments."""

from __future__ import annotations

import itertools

import torch
from monodetr.box_coder import EncodedBoxes
from monodetr.matcher import hungarian_match, matching_cost

COSTS = dict(cost_class=2.0, cost_box=5.0, cost_giou=2.0, cost_center=10.0)


def _targets(n, g):
    boxes = torch.cat([torch.rand(n, 2, generator=g) * 0.6 + 0.2, torch.rand(n, 4, generator=g) * 0.1 + 0.02], 1)
    return EncodedBoxes(labels=torch.randint(0, 3, (n,), generator=g), boxes=boxes, depth=torch.ones(n),
                        dims=torch.ones(n, 3), heading_bin=torch.zeros(n, dtype=torch.long), heading_res=torch.zeros(n),
                        boxes2d_px=torch.zeros(n, 4))


def _brute(cost):
    Q, N = cost.shape
    best = None
    for perm in itertools.permutations(range(Q), N):
        c = sum(cost[perm[j], j].item() for j in range(N))
        if best is None or c < best[0] - 1e-12:
            best = (c, perm)
    return best


def test_matcher_equals_brute_force_per_group():
    g = torch.Generator().manual_seed(0)
    for trial in range(6):
        q, groups, n = 5, 2, 1 + trial % 3
        logits = torch.randn(1, q * groups, 3, generator=g)
        boxes = torch.rand(1, q * groups, 6, generator=g) * 0.3 + 0.05
        t = _targets(n, g)
        (qi, ti), = hungarian_match(logits=logits, boxes=boxes, targets=[t], groups=groups, **COSTS)
        assert len(qi) == n * groups
        cost = matching_cost(logits=logits[0], boxes=boxes[0], target=t, **COSTS)
        for gi in range(groups):
            sel = (qi >= gi * q) & (qi < (gi + 1) * q)
            got = sum(cost[a, b].item() for a, b in zip(qi[sel].tolist(), ti[sel].tolist()))
            best, _ = _brute(cost[gi * q:(gi + 1) * q])
            assert abs(got - best) < 1e-6
            assert sorted(ti[sel].tolist()) == list(range(n))


def test_matcher_prefers_the_obvious_query():
    g = torch.Generator().manual_seed(1)
    t = _targets(1, g)
    boxes = torch.rand(1, 4, 6, generator=g) * 0.2
    boxes[0, 2] = t.boxes[0]
    logits = torch.zeros(1, 4, 3)
    (qi, ti), = hungarian_match(logits=logits, boxes=boxes, targets=[t], groups=1, **COSTS)
    assert qi.tolist() == [2] and ti.tolist() == [0]


def test_matcher_empty_targets():
    (qi, ti), = hungarian_match(logits=torch.zeros(1, 4, 3), boxes=torch.rand(1, 4, 6), targets=[EncodedBoxes.empty()],
                                groups=2, **COSTS)
    assert qi.numel() == 0 and ti.numel() == 0
