"""PCA yaw and robust extents on points sampled from known boxes."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.geometry.boxes import bottom_to_center
from plot_train.geometry.pca import pca_yaw, robust_extents
from plot_train.geometry.rotations import wrap_angle, yaw_to_matrix


def _box_points(ry, dims_hwl=(1.5, 1.8, 4.2), loc=(2.0, 1.6, 15.0), n=3000, seed=0):
    rng = np.random.default_rng(seed)
    h, w, length = dims_hwl
    obj = (rng.random((n, 3)) - [0.5, 1.0, 0.5]) * [length, h, w]  # y in [-h, 0]: bottom at 0
    return obj @ yaw_to_matrix(ry).T + np.asarray(loc)


def test_convention_pca_yaw_axis_aligned():
    assert abs(pca_yaw(_box_points(0.0))) < 0.02  # length along camera x
    assert abs(abs(pca_yaw(_box_points(-np.pi / 2))) - np.pi / 2) < 0.02  # length along z


@settings(max_examples=30, deadline=None)
@given(st.floats(-np.pi, np.pi, exclude_max=True), st.integers(0, 1000))
def test_pca_yaw_recovers_yaw_modulo_pi(ry, seed):
    got = pca_yaw(_box_points(ry, seed=seed))
    assert -np.pi / 2 <= got < np.pi / 2
    # Heading has no sign for PCA: compare modulo pi.
    d = wrap_angle(2 * (got - ry)) / 2
    assert abs(d) < 0.03


def test_pca_yaw_degenerate():
    assert pca_yaw(np.zeros((1, 3))) == 0.0
    assert pca_yaw(np.full((5, 3), np.nan)) == 0.0
    ring = np.c_[np.cos(np.linspace(0, 2 * np.pi, 8, endpoint=False)), np.zeros(8),
                 np.sin(np.linspace(0, 2 * np.pi, 8, endpoint=False))]
    assert pca_yaw(ring) == 0.0  # isotropic: no major axis


@settings(max_examples=30, deadline=None)
@given(st.floats(-np.pi, np.pi, exclude_max=True), st.integers(0, 1000))
def test_robust_extents_recover_box_despite_outliers(ry, seed):
    dims = np.array([1.5, 1.8, 4.2])
    loc = np.array([2.0, 1.6, 15.0])
    pts = _box_points(ry, dims, loc, n=4000, seed=seed)
    rng = np.random.default_rng(seed + 1)
    stray = loc + rng.normal(scale=8.0, size=(40, 3))  # 1 % far outliers (depth bleeding)
    center, ext = robust_extents(np.r_[pts, stray], ry, low=2, high=98)
    # Uniform points: the 2..98 percentile span is 96 % of the side; outliers barely move it.
    assert np.allclose(ext, 0.96 * dims[[2, 0, 1]], rtol=0.03)
    assert np.allclose(center, bottom_to_center(loc, dims), atol=0.08)
    full_c, full_e = robust_extents(pts, ry, 0, 100)
    assert np.allclose(full_e, dims[[2, 0, 1]], rtol=0.01)


def test_robust_extents_edge_cases():
    c, e = robust_extents(np.full((3, 3), np.nan), 0.0)
    assert np.array_equal(c, np.zeros(3)) and np.array_equal(e, np.zeros(3))
    with pytest.raises(ValueError, match="percentiles"):
        robust_extents(np.zeros((3, 3)), 0.0, low=50, high=10)
