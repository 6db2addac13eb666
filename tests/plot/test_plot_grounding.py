"""Temporal grounding: query sampling, tracked-mask IoU, Hungarian matching."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.perception.protocols import Instances
from plot_train.plot.config import GroundingConfig
from plot_train.plot.grounding import build_queries, hull_mask_iou, hungarian, mask_boxes


def _rect_mask(h, w, left, top, right, bottom):
    m = np.zeros((h, w), bool)
    m[top:bottom + 1, left:right + 1] = True
    return m


@settings(max_examples=30, deadline=None)
@given(st.integers(5, 40), st.integers(5, 30), st.integers(0, 30), st.integers(0, 20))
def test_hull_of_rectangle_corners_matches_exact_iou(wid, hei, dx, dy):
    # hull of the 4 corners of rectangle A is A itself: IoU(A, B) is known in closed form
    H, W = 80, 120
    a = (10, 10, 10 + wid, 10 + hei)
    b = (10 + dx, 10 + dy, 10 + dx + 20, 10 + dy + 15)
    ma, mb = _rect_mask(H, W, *a), _rect_mask(H, W, *b)
    pts = np.array([[a[0], a[1]], [a[2], a[1]], [a[2], a[3]], [a[0], a[3]]], np.float32)
    exact = (ma & mb).sum() / (ma | mb).sum()
    got = hull_mask_iou(pts, mb, mask_boxes(mb[None])[0])
    assert abs(got - exact) < 1e-9


def test_hungarian_maximises_sum_and_rejects_low_iou():
    iou = np.array([[0.9, 0.8], [0.85, 0.1], [0.3, 0.35]])
    pairs = hungarian(iou, 0.4)
    # greedy would take (0,0) and leave row 1 with 0.1; the optimum is (0,1) + (1,0); row 2 < 0.4
    assert sorted(pairs) == [(0, 1), (1, 0)]
    assert hungarian(np.zeros((0, 3)), 0.4) == []


def test_queries_inside_masks_and_background_outside():
    H, W = 60, 90
    m1, m2 = _rect_mask(H, W, 5, 5, 30, 30), _rect_mask(H, W, 50, 20, 80, 50)
    inst = Instances(np.stack([m1, m2]), ["Car", "Car"], np.array([0.9, 0.8]))
    grounding = GroundingConfig(object_points=20, object_mask_erode=1, background_points=100,
                                background_query_every=1, background_margin=3)
    q, obj, bg = build_queries([inst, inst], (H, W), grounding, seed=0)
    for (t, k), idx in obj.items():
        m = [m1, m2][k]
        assert len(idx) == 20 and (q[idx, 0] == t).all()
        assert m[q[idx, 2].astype(int), q[idx, 1].astype(int)].all()
    union = m1 | m2
    assert len(bg) == 100 and not union[q[bg, 2].astype(int), q[bg, 1].astype(int)].any()
    # seeded: the same seed gives the same queries
    q2, _, _ = build_queries([inst, inst], (H, W), grounding, seed=0)
    assert np.array_equal(q, q2)
