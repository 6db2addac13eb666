"""Rotations: KITTI yaw convention pinned, yaw <-> matrix and SO(3) helpers."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.geometry.rotations import (
    matrix_to_rotvec,
    matrix_to_yaw,
    project_to_so3,
    random_rotation,
    rotation_angle,
    rotvec_to_matrix,
    wrap_angle,
    yaw_to_matrix,
)

angles = st.floats(-20.0, 20.0, allow_nan=False)


def test_convention_yaw_zero_heads_along_camera_x():
    # KITTI devkit readme: ry = 0 means the object faces the camera's x axis (to the right).
    assert np.allclose(yaw_to_matrix(0.0) @ [1, 0, 0], [1, 0, 0])


def test_convention_yaw_minus_half_pi_heads_forward_along_z():
    # R_y(-pi/2) @ (1, 0, 0) = (cos, 0, -sin) = (0, 0, 1): a car driving away from the camera.
    assert np.allclose(yaw_to_matrix(-np.pi / 2) @ [1, 0, 0], [0, 0, 1], atol=1e-12)
    # ... and +pi/2 towards the camera.
    assert np.allclose(yaw_to_matrix(np.pi / 2) @ [1, 0, 0], [0, 0, -1], atol=1e-12)


def test_convention_yaw_matrix_is_the_kitti_one():
    c, s = np.cos(0.3), np.sin(0.3)
    assert np.allclose(yaw_to_matrix(0.3), [[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_convention_wrap_angle_half_open():
    assert wrap_angle(np.pi) == -np.pi
    assert wrap_angle(-np.pi) == -np.pi
    assert np.isclose(wrap_angle(3 * np.pi / 2), -np.pi / 2)
    assert isinstance(wrap_angle(1.0), float)
    assert wrap_angle(np.array([0.0, 2 * np.pi])).shape == (2,)


@settings(max_examples=60, deadline=None)
@given(angles)
def test_wrap_angle_range_and_equivalence(a):
    w = wrap_angle(a)
    assert -np.pi <= w < np.pi
    assert np.isclose(np.cos(w), np.cos(a)) and np.isclose(np.sin(w), np.sin(a))


@settings(max_examples=60, deadline=None)
@given(angles)
def test_yaw_matrix_roundtrip_and_orthonormal(ry):
    R = yaw_to_matrix(ry)
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    back = matrix_to_yaw(R)
    assert -np.pi <= back < np.pi
    assert abs(wrap_angle(back - ry)) < 1e-9


def test_yaw_batched_shapes():
    ry = np.linspace(-3, 3, 12).reshape(3, 4)
    R = yaw_to_matrix(ry)
    assert R.shape == (3, 4, 3, 3)
    assert np.allclose(matrix_to_yaw(R), ry)


def test_matrix_to_yaw_ignores_small_tilt():
    # A yaw of 0.7 followed by a 2 degree pitch about x: the closest pure yaw is still 0.7.
    tilt = rotvec_to_matrix(np.array([np.deg2rad(2.0), 0, 0]))
    assert abs(matrix_to_yaw(tilt @ yaw_to_matrix(0.7)) - 0.7) < 1e-3


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_rotvec_roundtrip_and_angle(seed):
    R = random_rotation(seed)
    assert np.isclose(np.linalg.det(R), 1.0)
    rv = matrix_to_rotvec(R)
    assert np.allclose(rotvec_to_matrix(rv), R, atol=1e-9)
    assert np.isclose(rotation_angle(R), np.linalg.norm(rv), atol=1e-7)


def test_project_to_so3_fixes_noise_and_reflection():
    R = random_rotation(3)
    noisy = R + 1e-3 * np.random.default_rng(0).normal(size=(3, 3))
    P = project_to_so3(noisy)
    assert np.isclose(np.linalg.det(P), 1.0) and rotation_angle(P.T @ R) < 5e-3
    mirror = R @ np.diag([1, 1, -1])
    assert np.isclose(np.linalg.det(project_to_so3(mirror)), 1.0)
