"""Camera: projection round trips, depth maps to points, intrinsics under resize and crop."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.geometry.camera import (
    backproject,
    crop_intrinsics,
    depth_to_points,
    project_points,
    scale_intrinsics,
)

K_KITTI = np.array([[707.0493, 0.0, 604.0814], [0.0, 707.0493, 180.5066], [0.0, 0.0, 1.0]])


def test_convention_projection_axes():
    # x right -> u grows, y down -> v grows, on the optical axis -> principal point.
    uv, z = project_points(np.array([[0.0, 0.0, 10.0], [1.0, 0.0, 10.0], [0.0, 1.0, 10.0]]), K_KITTI)
    assert np.allclose(uv[0], [604.0814, 180.5066])
    assert uv[1, 0] > uv[0, 0] and np.isclose(uv[1, 1], uv[0, 1])
    assert uv[2, 1] > uv[0, 1] and np.isclose(uv[2, 0], uv[0, 0])
    assert np.allclose(uv[1], [604.0814 + 70.70493, 180.5066]) and np.allclose(z, 10.0)


def test_points_behind_camera_get_nan_pixels():
    uv, z = project_points(np.array([[1.0, 1.0, -5.0], [1.0, 1.0, 0.0], [1.0, 1.0, 5.0]]), K_KITTI)
    assert np.isnan(uv[:2]).all() and np.isfinite(uv[2]).all()
    assert np.allclose(z, [-5, 0, 5])


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(-30, 30), st.floats(-5, 5), st.floats(0.5, 80)), min_size=1, max_size=20))
def test_project_backproject_roundtrip(pts):
    X = np.array(pts)
    uv, z = project_points(X, K_KITTI)
    assert np.allclose(backproject(uv, z, K_KITTI), X, atol=1e-9)


def test_shape_errors_name_the_argument():
    with pytest.raises(ValueError, match=r"points_cam: expected shape \(\*, 3\), got \(4, 2\)"):
        project_points(np.zeros((4, 2)), K_KITTI)
    with pytest.raises(ValueError, match="K: expected shape"):
        project_points(np.zeros((4, 3)), np.eye(4))


def test_depth_to_points_hand_made():
    K = np.array([[100.0, 0, 2.0], [0, 100.0, 1.0], [0, 0, 1]])
    depth = np.zeros((3, 5), np.float32)
    depth[1, 2] = 10.0  # the principal point -> (0, 0, 10)
    depth[0, 4] = 5.0  # u=4, v=0 -> x = (4-2)/100*5 = 0.1, y = (0-1)/100*5 = -0.05
    depth[2, 0] = np.nan  # invalid
    depth[2, 1] = np.inf  # invalid
    depth[2, 3] = -1.0  # invalid
    pts, pix = depth_to_points(depth, K)
    # Row-major order: (u=4, v=0) first, then (u=2, v=1).
    assert pix.tolist() == [[4, 0], [2, 1]] and pix.dtype == np.int64
    assert np.allclose(pts, [[0.1, -0.05, 5.0], [0.0, 0.0, 10.0]])
    mask = np.zeros((3, 5), bool)
    mask[1, 2] = True
    pts_m, pix_m = depth_to_points(depth, K, mask=mask)
    assert pix_m.tolist() == [[2, 1]]


def test_depth_to_points_stride_and_reprojection():
    rng = np.random.default_rng(0)
    depth = rng.uniform(1, 50, size=(40, 60)).astype(np.float32)
    pts, pix = depth_to_points(depth, K_KITTI, stride=3)
    assert len(pts) == 14 * 20 and np.all(pix % 3 == 0)
    uv, z = project_points(pts, K_KITTI)
    assert np.allclose(uv, pix, atol=1e-6) and np.allclose(z, depth[pix[:, 1], pix[:, 0]])
    with pytest.raises(ValueError, match="mask"):
        depth_to_points(depth, K_KITTI, mask=np.ones((3, 3), bool))


def _blob(h, w, u0, v0, sigma=2.0):
    v, u = np.mgrid[0:h, 0:w]
    return np.exp(-((u - u0) ** 2 + (v - v0) ** 2) / (2 * sigma**2))


def _centroid(img):
    v, u = np.mgrid[0:img.shape[0], 0:img.shape[1]]
    return np.array([(img * u).sum() / img.sum(), (img * v).sum() / img.sum()])


@pytest.mark.parametrize("new_w,new_h", [(240, 120), (90, 45), (160, 40)])
def test_convention_scale_intrinsics_matches_cv2_resize(new_w, new_h):
    # A blob seen at pixel (u0, v0) = K @ X; after cv2.resize the blob must sit where the
    # scaled K projects X (pixel centres at integer coordinates, the half-pixel convention).
    K = np.array([[100.0, 0, 57.3], [0, 100.0, 31.7], [0, 0, 1]])
    X = np.array([[0.05, -0.02, 1.0]])
    (u0, v0), = project_points(X, K)[0]
    img = _blob(60, 120, u0, v0, sigma=4.0).astype(np.float32)
    small = cv2.resize(img, (new_w, new_h), interpolation=cv2.INTER_LINEAR if new_w > 120 else cv2.INTER_AREA)
    K2 = scale_intrinsics(K, new_w / 120, new_h / 60)
    (u1, v1), = project_points(X, K2)[0]
    assert np.allclose(_centroid(small), [u1, v1], atol=0.05)
    naive = K[0, 2] * new_w / 120  # the cx * sx shortcut misses by 0.5 (sx - 1)
    assert abs(naive - K2[0, 2]) == pytest.approx(abs(0.5 * (new_w / 120 - 1)))


def test_crop_intrinsics_moves_principal_point():
    K = np.array([[100.0, 0, 57.3], [0, 100.0, 31.7], [0, 0, 1]])
    X = np.array([[0.05, -0.02, 1.0]])
    (u0, v0), = project_points(X, K)[0]
    img = _blob(60, 120, u0, v0)
    crop = img[10:50, 20:100]
    (u1, v1), = project_points(X, crop_intrinsics(K, 20, 10))[0]
    assert np.allclose(_centroid(crop), [u1, v1], atol=1e-3)
    assert np.allclose([u1, v1], [u0 - 20, v0 - 10])
