"""Sparse depth for track lifting: interpolation over the returns' triangles vs the nearest return,
against the exact depth of a ray-cast scene sampled on LiDAR-like rings."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.plot import _geom as G
from plot_train.plot.config import CameraConfig
from plot_train.plot.pipeline import depths_for_tracks
from tests.plot.plot_fakeworld import GROUND_Y, ring_depth


def test_triangles_beat_the_nearest_return_against_the_exact_depth(scene):
    exact = scene.depth(0)
    sparse = ring_depth(exact, scene.K)
    assert 0.02 < (sparse > 0).mean() < 0.3  # sparse as projected LiDAR is
    near = G.fill_sparse_depth(sparse)
    tri = G.interpolate_sparse_depth(sparse)
    both = (near > 0) & (tri > 0) & (sparse == 0) & (exact > 0)
    v, u = np.nonzero(both)
    rel_near = np.abs(near[both] - exact[both]) / exact[both]
    rel_tri = np.abs(tri[both] - exact[both]) / exact[both]
    print("median relative error nearest / triangles:", np.median(rel_near), np.median(rel_tri))
    assert np.median(rel_tri) < 0.5 * np.median(rel_near)
    # the road between two rings is a plane: 1/z is linear there, so the triangles give its exact depth
    y = (v - scene.K[1, 2]) / scene.K[1, 1] * exact[both]
    road = (np.abs(y - GROUND_Y) < 0.01) & (scene.instance_map(0)[both] < 0)
    assert road.sum() > 500
    assert np.median(rel_tri[road]) < 1e-3 and np.median(rel_near[road]) > 5e-3


def test_the_switch_picks_the_fill_and_leaves_dense_depth_alone(scene):
    exact = np.stack([scene.depth(t) for t in range(2)])
    sparse = np.stack([ring_depth(d, scene.K) for d in exact])
    assert depths_for_tracks(exact, CameraConfig(sparse_depth="triangles")) is exact
    near = depths_for_tracks(sparse, CameraConfig(sparse_depth="nearest"))
    tri = depths_for_tracks(sparse, CameraConfig(sparse_depth="triangles"))
    assert np.array_equal(near[0], G.fill_sparse_depth(sparse[0]))
    assert np.array_equal(tri[1], G.interpolate_sparse_depth(sparse[1]))
    keep = sparse > 0
    assert np.array_equal(tri[keep], sparse[keep])  # the returns keep their own depth


@settings(max_examples=25, deadline=None)
@given(st.floats(-4e-5, 4e-5), st.floats(1e-5, 4e-4), st.floats(0.02, 0.2), st.integers(2, 6))
def test_a_plane_is_interpolated_exactly(a, b, c, row_step):
    """Any plane not through the camera has 1/z = a u + b v + c: the triangles between rows of returns
    reproduce it to float rounding wherever they are used."""
    H, W = 96, 160
    v, u = np.mgrid[0:H, 0:W]
    inv = a * u + b * v + c
    exact = (1.0 / inv).astype(np.float32)
    sparse = np.where((v % row_step == 0), exact, 0.0).astype(np.float32)
    out = G.interpolate_sparse_depth(sparse, max_edge_px=2.0 * row_step + 1, max_depth_ratio=1.5)
    # between the first and last row of returns, off the border columns (the 0.01 px jitter can put a
    # border pixel just outside the hull, where the nearest return fills it)
    inner = (v <= (H - 1) // row_step * row_step) & (sparse == 0) & (u > 0) & (u < W - 1)
    assert np.allclose(out[inner], exact[inner], rtol=1e-4)


def test_triangles_do_not_bridge_an_object_edge_or_a_gap():
    H, W = 60, 120
    v, u = np.mgrid[0:H, 0:W]
    exact = np.where(u < 60, 10.0, 30.0).astype(np.float32)  # a car's side at 10 m before a wall at 30 m
    sparse = np.where(v % 4 == 0, exact, 0.0).astype(np.float32)
    sparse[:, 80:100] = 0.0  # a 20 px gap without returns (a black car, glass)
    out = G.interpolate_sparse_depth(sparse, max_edge_px=12.0, max_depth_ratio=1.25)
    vals = out[out > 0]
    assert np.isin(vals, [10.0, 30.0]).all()  # nothing in between the two surfaces
    assert (out[:57, 86:94] == 0).all()  # the gap's middle is over 4 px from any return: left empty


def test_degenerate_sparse_maps_do_not_raise():
    empty = np.zeros((20, 30), np.float32)
    assert (G.interpolate_sparse_depth(empty) == 0).all()
    line = empty.copy()
    line[5, :] = 7.0  # collinear returns: no triangle, nearest fill only
    out = G.interpolate_sparse_depth(line)
    assert np.isin(out[out > 0], [7.0]).all() and (out[5] == 7.0).all()
