"""4x4 transforms on points and boxes."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.geometry.boxes import box7_corners
from plot_train.geometry.registration import umeyama
from plot_train.geometry.rotations import random_rotation, yaw_to_matrix
from plot_train.geometry.transforms import invert_transform, make_transform, transform_box7, transform_points


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.2, 5.0))
def test_invert_roundtrip(seed, scale):
    rng = np.random.default_rng(seed)
    T = make_transform(random_rotation(rng), rng.normal(size=3) * 10, scale)
    assert np.allclose(invert_transform(T) @ T, np.eye(4), atol=1e-9)
    P = rng.normal(size=(5, 3))
    assert np.allclose(transform_points(invert_transform(T), transform_points(T, P)), P)


@settings(max_examples=30, deadline=None)
@given(st.floats(-np.pi, np.pi, exclude_max=True), st.floats(-np.pi, np.pi, exclude_max=True))
def test_transform_box7_moves_corners_rigidly_for_yaw(yaw, ry):
    # For a yaw-only transform, moving the box = moving its 8 corners.
    T = make_transform(yaw_to_matrix(yaw), np.array([1.0, 0.2, -3.0]))
    b = np.array([[2.0, 1.6, 15.0, 1.5, 1.7, 4.0, ry]])
    moved = transform_box7(T, b)
    assert np.allclose(box7_corners(moved), transform_points(T, box7_corners(b)), atol=1e-9)
    assert -np.pi <= moved[0, 6] < np.pi


def test_registration_matrix_is_a_transform():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(30, 3))
    T = make_transform(random_rotation(rng), np.array([1.0, 2.0, 3.0]), 1.5)
    reg = umeyama(src, transform_points(T, src), with_scale=True)
    assert np.allclose(reg.matrix(), T)
