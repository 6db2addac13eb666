"""IoU: properties (hypothesis), a slow polygon-clipping reference, conventions and the torch twins."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.geometry.iou import (
    bev_rectangles,
    iou_2d,
    iou_2d_torch,
    iou_3d,
    iou_3d_torch,
    iou_bev,
    iou_bev_torch,
    pairwise_overlap,
)
from tests.eval._ref_geometry import ref_iou

coord = st.floats(-5, 5, allow_nan=False)
size = st.floats(0.3, 5, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)
box7 = st.tuples(coord, st.floats(0, 2), coord, size, size, size, angle)


@settings(max_examples=150, deadline=None)
@given(a=box7, b=box7)
def test_bev_3d_match_slow_reference_and_properties(a, b):
    A, B = np.array([a]), np.array([b])
    for fn, three in ((iou_bev, False), (iou_3d, True)):
        ab, ba = fn(A, B)[0, 0], fn(B, A)[0, 0]
        assert 0.0 <= ab <= 1.0 + 1e-12
        assert ab == pytest.approx(ba, abs=1e-9)  # symmetric
        assert ab == pytest.approx(ref_iou(a, b, three), abs=1e-7)
        assert fn(A, A)[0, 0] == pytest.approx(1.0, abs=1e-9)  # identical


@settings(max_examples=60, deadline=None)
@given(a=box7, dx=st.floats(11, 50))
def test_disjoint_is_zero(a, dx):
    b = list(a)
    b[0] += dx
    assert iou_bev(np.array([a]), np.array([b]))[0, 0] == 0.0
    c = list(a)
    c[1] -= a[3] + 0.01  # stacked above, touching no volume
    assert iou_3d(np.array([a]), np.array([c]))[0, 0] == 0.0


def test_agrees_with_shapely_when_installed():
    shapely = pytest.importorskip("shapely")
    from shapely.geometry import Polygon

    rng = np.random.default_rng(3)
    a = np.column_stack([rng.uniform(-3, 3, 40), np.zeros(40), rng.uniform(-3, 3, 40), rng.uniform(1, 2, 40),
                         rng.uniform(0.5, 2, 40), rng.uniform(1, 5, 40), rng.uniform(-3.14, 3.14, 40)])
    ours = iou_bev(a, a[::-1].copy())
    ra, rb = bev_rectangles(a), bev_rectangles(a[::-1].copy())
    for i in range(40):
        pa, pb = Polygon(ra[i]), Polygon(rb[i])
        want = pa.intersection(pb).area / pa.union(pb).area
        assert ours[i, i] == pytest.approx(want, abs=1e-9), shapely.__version__


def test_convention_kitti_rotation_sign():
    # ry = +pi/2 turns the object's l axis (local +x) to camera -z: R_y(ry) (1, 0, 0) = (cos, 0, -sin).
    box = np.array([[0.0, 0.0, 0.0, 1.0, 1.0, 4.0, math.pi / 2]])
    r = bev_rectangles(box)[0]
    assert np.ptp(r[:, 0]) == pytest.approx(1.0)  # w along x
    assert np.ptp(r[:, 1]) == pytest.approx(4.0)  # l along z
    # Sign matters for off-centre pairs: a 4x1 box at ry=+0.3 vs one at (1, 0.3) with ry=+0.3 is a
    # shift along its own long axis only when the shift direction is (cos ry, -sin ry).
    a = np.array([[0, 0, 0, 1, 1, 4, 0.3]])
    b = np.array([[math.cos(0.3), 0, -math.sin(0.3), 1, 1, 4, 0.3]])
    assert iou_bev(a, b)[0, 0] == pytest.approx(3.0 / 5.0)  # overlap 3x1 of union 5x1


def test_convention_3d_bottom_centre_y_down():
    # Box A spans y in [0, 2] (bottom y=2, h=2); box B bottom y=3, h=2 spans [1, 3]: overlap 1 of 2.
    a = np.array([[0, 2.0, 10, 2.0, 2.0, 2.0, 0.0]])
    b = np.array([[0, 3.0, 10, 2.0, 2.0, 2.0, 0.0]])
    assert iou_3d(a, b)[0, 0] == pytest.approx(4.0 / (8 + 8 - 4))
    assert iou_bev(a, b)[0, 0] == pytest.approx(1.0)


def test_2d_devkit_no_plus_one_and_modes():
    a = np.array([[0, 0, 10, 10.0]])
    b = np.array([[5, 0, 15, 10.0], [10, 0, 20, 10.0]])
    assert iou_2d(a, b)[0].tolist() == pytest.approx([50 / 150, 0.0])  # touching = 0
    assert iou_2d(a, b, mode="a")[0, 0] == pytest.approx(0.5)
    assert pairwise_overlap(a, b[:1], "bbox", mode="b")[0] == pytest.approx(0.5)


def test_pairwise_equals_all_pairs_and_empty_inputs():
    rng = np.random.default_rng(0)
    a = np.column_stack([rng.uniform(-2, 2, (7, 3)), rng.uniform(1, 3, (7, 3)), rng.uniform(-3, 3, 7)])
    full = iou_3d(a, a)
    ii, jj = np.meshgrid(range(7), range(7), indexing="ij")
    assert np.allclose(pairwise_overlap(a[ii.ravel()], a[jj.ravel()], "3d").reshape(7, 7), full)
    assert iou_bev(np.zeros((0, 7)), a).shape == (0, 7)
    with pytest.raises(ValueError, match="shape"):
        iou_bev(np.zeros((3, 6)), a)


def test_torch_twins_match_numpy():
    rng = np.random.default_rng(1)
    a = np.column_stack([rng.uniform(-2, 2, (9, 3)), rng.uniform(1, 3, (9, 3)), rng.uniform(-3, 3, 9)])
    b = a[::-1].copy() + rng.normal(0, 0.3, a.shape)
    b[:, 3:6] = np.abs(b[:, 3:6])
    ta, tb = torch.tensor(a), torch.tensor(b)
    assert np.allclose(iou_bev_torch(ta, tb).numpy(), iou_bev(a, b), atol=1e-9)
    assert np.allclose(iou_3d_torch(ta, tb).numpy(), iou_3d(a, b), atol=1e-9)
    bx = np.column_stack([rng.uniform(0, 50, 5), rng.uniform(0, 50, 5)])
    bx = np.column_stack([bx, bx + rng.uniform(5, 30, (5, 2))])
    assert np.allclose(iou_2d_torch(torch.tensor(bx), torch.tensor(bx[::-1].copy())).numpy(),
                       iou_2d(bx, bx[::-1].copy()))
    # gradients flow through the BEV IoU
    ta.requires_grad_(True)
    iou_bev_torch(ta, tb).sum().backward()
    assert torch.isfinite(ta.grad).all()
