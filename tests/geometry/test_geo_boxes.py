"""KITTI boxes: corner order and yaw pinned, round trips, BEV, 2D boxes, horizontal flip."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.geometry.boxes import (
    alpha_to_ry,
    bev_corners,
    bottom_to_center,
    box2d_from_corners,
    box7_corners,
    box_corners,
    center_to_bottom,
    flip_horizontal_alpha,
    flip_horizontal_box2d,
    flip_horizontal_box7,
    flip_horizontal_image,
    flip_horizontal_location,
    flip_horizontal_ry,
    flip_horizontal_u,
    ry_to_alpha,
)
from plot_train.geometry.camera import project_points
from plot_train.geometry.rotations import wrap_angle

K_KITTI = np.array([[707.0493, 0.0, 604.0814], [0.0, 707.0493, 180.5066], [0.0, 0.0, 1.0]])
W, H = 1242, 375

boxes7 = st.tuples(st.floats(-20, 20), st.floats(-1, 3), st.floats(2, 60), st.floats(0.5, 4),
                   st.floats(0.3, 3), st.floats(0.3, 12), st.floats(-np.pi, np.pi, exclude_max=True))


def test_convention_corner_order_ry_zero():
    # The diagram in boxes.py for a box at (10, 2, 30), h=1.5, w=2, l=4, ry=0.
    c = box_corners(np.array([10.0, 2.0, 30.0]), np.array([1.5, 2.0, 4.0]), 0.0)
    expected = [[12, 2, 31], [12, 2, 29], [8, 2, 29], [8, 2, 31],
                [12, 0.5, 31], [12, 0.5, 29], [8, 0.5, 29], [8, 0.5, 31]]
    assert np.allclose(c, expected)


def test_convention_ry_minus_half_pi_points_front_corners_away():
    # Heading along +z: the front corners 0, 1 (object +x) are farther from the camera.
    c = box_corners(np.array([0.0, 1.5, 20.0]), np.array([1.5, 1.8, 4.0]), -np.pi / 2)
    assert np.allclose(c[[0, 1], 2], 22.0) and np.allclose(c[[2, 3], 2], 18.0)
    # object +z (corner 0 side) then points to camera -x... check: corner 0 = (+l/2, 0, +w/2)
    # maps to (w/2 * sin(-pi/2), 0, l/2) -> x = -0.9.
    assert np.isclose(c[0, 0], -0.9) and np.isclose(c[1, 0], 0.9)


def test_convention_alpha_straight_ahead():
    # A car right in front (x = 0) driving away (ry = -pi/2) is seen from behind: alpha = -pi/2.
    assert np.isclose(ry_to_alpha(-np.pi / 2, 0.0, 20.0), -np.pi / 2)
    # Same car off to the right at 45 degrees: alpha = ry - pi/4.
    assert np.isclose(ry_to_alpha(-np.pi / 2, 20.0, 20.0), wrap_angle(-np.pi / 2 - np.pi / 4))


def _box_from_corners(c):
    """Independent reference: location, dims, ry read back off the 8 corners."""
    loc = c[:4].mean(0)
    h = c[0, 1] - c[4, 1]
    length = np.linalg.norm(c[0] - c[3])
    w = np.linalg.norm(c[0] - c[1])
    d = c[0] - c[3]  # object +x in the camera frame: (cos ry, 0, -sin ry)
    return loc, np.array([h, w, length]), np.arctan2(-d[2], d[0])


@settings(max_examples=60, deadline=None)
@given(boxes7)
def test_corners_box_roundtrip(b):
    b = np.array(b)
    c = box7_corners(b[None])[0]
    loc, dims, ry = _box_from_corners(c)
    assert np.allclose(loc, b[:3]) and np.allclose(dims, b[3:6])
    assert abs(wrap_angle(ry - b[6])) < 1e-9
    # Bottom face at the location's height, top face h above it (y down).
    assert np.allclose(c[:4, 1], b[1]) and np.allclose(c[4:, 1], b[1] - b[3])


@settings(max_examples=60, deadline=None)
@given(boxes7)
def test_alpha_ry_roundtrip(b):
    x, _, z, *_, ry = b
    a = ry_to_alpha(ry, x, z)
    assert -np.pi <= a < np.pi
    assert abs(wrap_angle(alpha_to_ry(a, x, z) - ry)) < 1e-12


def test_batched_shapes():
    b = np.random.default_rng(0).uniform(1, 3, size=(2, 5, 7))
    assert box7_corners(b).shape == (2, 5, 8, 3)
    assert bev_corners(b[..., :3], b[..., 3:6], b[..., 6]).shape == (2, 5, 4, 2)
    assert np.asarray(ry_to_alpha(b[..., 6], b[..., 0], b[..., 2])).shape == (2, 5)


@settings(max_examples=40, deadline=None)
@given(boxes7)
def test_bottom_center_roundtrip(b):
    b = np.array(b)
    c = bottom_to_center(b[:3], b[3:6])
    assert np.allclose(c, box7_corners(b).mean(0))  # the centroid of the 8 corners
    assert np.allclose(center_to_bottom(c, b[3:6]), b[:3])


@settings(max_examples=40, deadline=None)
@given(boxes7)
def test_bev_rectangle(b):
    b = np.array(b)
    q = bev_corners(b[:3], b[3:6], b[6])
    x, z = q[:, 0], q[:, 1]
    # Shoelace: signed area -l*w (clockwise with x right, z up), any yaw.
    signed = 0.5 * np.sum(x * np.roll(z, -1) - np.roll(x, -1) * z)
    assert np.isclose(signed, -b[4] * b[5])
    assert np.allclose(q.mean(0), b[[0, 2]])


def test_box2d_in_front_is_tight_projection():
    c = box7_corners(np.array([[2.0, 1.6, 15.0, 1.5, 1.7, 4.0, 0.3]]))
    uv, _ = project_points(c[0], K_KITTI)
    box = box2d_from_corners(c, K_KITTI, W, H)[0]
    assert np.allclose(box, [uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])


def _reference_box2d(box7, K, w, h, near=0.1, n=40):
    """Slow reference: project a dense sample of the box surface in front of the near plane."""
    b = np.asarray(box7)
    g = np.linspace(-0.5, 0.5, n)
    pts = []
    for axis in range(3):
        for side in (-0.5, 0.5):
            a, bb = np.meshgrid(g, g)
            face = np.zeros((n * n, 3))
            others = [k for k in range(3) if k != axis]
            face[:, axis] = side
            face[:, others[0]] = a.ravel()
            face[:, others[1]] = bb.ravel()
            pts.append(face)
    unit = np.concatenate(pts)  # unit cube surface, object axes (x, y, z) in [-0.5, 0.5]
    obj = unit * [b[5], b[3], b[4]] - [0, b[3] / 2, 0]
    c, s = np.cos(b[6]), np.sin(b[6])
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    P = obj @ R.T + b[:3]
    P = P[P[:, 2] >= near]
    uv = P[:, :2] / P[:, 2:3] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    return np.array([np.clip(uv[:, 0].min(), 0, w - 1), np.clip(uv[:, 1].min(), 0, h - 1),
                     np.clip(uv[:, 0].max(), 0, w - 1), np.clip(uv[:, 1].max(), 0, h - 1)])


@pytest.mark.parametrize("box7", [
    [3.0, 1.6, 1.5, 1.5, 1.7, 4.5, 0.0],  # straddles the near plane, half behind the camera
    [-2.0, 1.6, 0.8, 1.5, 1.7, 4.5, 1.0],
    [0.5, 1.6, 6.0, 1.5, 1.7, 4.5, -0.4],  # in front, clipped by the image bottom
])
def test_box2d_partly_behind_camera_matches_dense_reference(box7):
    got = box2d_from_corners(box7_corners(np.array([box7])), K_KITTI, W, H)[0]
    ref = _reference_box2d(box7, K_KITTI, W, H)
    # The reference samples faces on a 40 x 40 grid: extremes on edges are sampled exactly.
    assert np.allclose(got, ref, atol=1e-6)


def test_box2d_invisible_boxes():
    behind = box7_corners(np.array([[0.0, 1.6, -10.0, 1.5, 1.7, 4.0, 0.0]]))
    assert np.array_equal(box2d_from_corners(behind, K_KITTI, W, H)[0], np.zeros(4))
    right = box7_corners(np.array([[200.0, 1.6, 10.0, 1.5, 1.7, 4.0, 0.0]]))
    left, _, right_edge, _ = box2d_from_corners(right, K_KITTI, W, H)[0]
    assert right_edge <= left  # zero width on the border: not visible


def test_convention_flip_matches_cv2():
    img = np.arange(2 * 5 * 3, dtype=np.uint8).reshape(2, 5, 3)
    assert np.array_equal(flip_horizontal_image(img), cv2.flip(img, 1))
    # Pixel column c moves to W - 1 - c, so coordinates map u -> W - 1 - u.
    assert np.array_equal(flip_horizontal_image(img)[:, 4 - 1], img[:, 1])
    assert flip_horizontal_u(1.0, 5) == 3.0
    assert np.allclose(flip_horizontal_box2d(np.array([[1.0, 0.0, 2.5, 1.0]]), 5), [[1.5, 0.0, 3.0, 1.0]])


@settings(max_examples=40, deadline=None)
@given(st.floats(-20, 20), st.floats(-2, 3), st.floats(1, 70))
def test_flipped_location_projects_to_flipped_pixel(x, y, z):
    X = np.array([[x, y, z]])
    u = project_points(X, K_KITTI)[0][0]
    u_f = project_points(flip_horizontal_location(X, K_KITTI, W), K_KITTI)[0][0]
    assert np.allclose(u_f, [W - 1 - u[0], u[1]], atol=1e-8)


def test_flip_angles():
    assert np.isclose(flip_horizontal_alpha(0.3), np.pi - 0.3)
    assert np.isclose(flip_horizontal_alpha(-np.pi / 2), -np.pi / 2)  # seen from behind stays so
    assert np.isclose(flip_horizontal_ry(0.0), -np.pi)  # heading right -> heading left
    assert np.isclose(flip_horizontal_ry(-np.pi / 2), -np.pi / 2)  # driving away stays so


@settings(max_examples=40, deadline=None)
@given(boxes7)
def test_flip_box7_centred_principal_point_is_exact(b):
    # With cx = (W - 1) / 2 the flip is the mirror x -> -x: corners project exactly onto the
    # flipped 2D box, and ry' = pi - ry.
    K = K_KITTI.copy()
    K[0, 2] = (W - 1) / 2
    b = np.array([b])
    f = flip_horizontal_box7(b, K, W)
    assert np.allclose(f[0, 0], -b[0, 0]) and np.isclose(wrap_angle(f[0, 6] - flip_horizontal_ry(b[0, 6])), 0, atol=1e-9)
    box = box2d_from_corners(box7_corners(b), K, W, H)
    fbox = box2d_from_corners(box7_corners(f), K, W, H)
    visible = (box[:, 2] > box[:, 0]) & (box[:, 0] > 0) & (box[:, 2] < W - 1)
    if visible.all():
        assert np.allclose(fbox, flip_horizontal_box2d(box, W), atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(st.floats(-15, 15), st.floats(8, 60), st.floats(-np.pi, np.pi, exclude_max=True))
def test_flip_box7_kitti_intrinsics_close_and_consistent(x, z, ry):
    b = np.array([[x, 1.6, z, 1.5, 1.7, 4.2, ry]])
    f = flip_horizontal_box7(b, K_KITTI, W)
    # The label stays self-consistent: alpha' = pi - alpha and alpha' = ry' - atan2(x', z').
    a, a_f = ry_to_alpha(b[0, 6], x, z), ry_to_alpha(f[0, 6], f[0, 0], f[0, 2])
    assert abs(wrap_angle(a_f - flip_horizontal_alpha(a))) < 1e-9
    box = box2d_from_corners(box7_corners(b), K_KITTI, W, H)
    fbox = box2d_from_corners(box7_corners(f), K_KITTI, W, H)
    inside = (box[0, 0] > 1) & (box[0, 2] < W - 2) & (box[0, 1] > 1) & (box[0, 3] < H - 2)
    if inside:
        # With KITTI's off-centre principal point no rigid box can match exactly; the error
        # falls as 1/z: measured max over 7,000 random 4.2 m cars ~ 58 px m / z.
        assert np.abs(fbox - flip_horizontal_box2d(box, W)).max() < 70.0 / z


def test_flip_box7_beats_plain_pi_minus_ry_on_kitti():
    # Why ry' = alpha' + atan2(x', z') rather than pi - ry: it lands closer to the flipped box.
    rng = np.random.default_rng(0)
    err_ours, err_plain = [], []
    for _ in range(300):
        b = np.array([[rng.uniform(-10, 10), 1.6, rng.uniform(10, 40), 1.5, 1.7, 4.2,
                       rng.uniform(-np.pi, np.pi)]])
        target = flip_horizontal_box2d(box2d_from_corners(box7_corners(b), K_KITTI, W, H), W)
        f = flip_horizontal_box7(b, K_KITTI, W)
        g = f.copy()
        g[0, 6] = flip_horizontal_ry(b[0, 6])
        err_ours.append(np.abs(box2d_from_corners(box7_corners(f), K_KITTI, W, H) - target).max())
        err_plain.append(np.abs(box2d_from_corners(box7_corners(g), K_KITTI, W, H) - target).max())
    assert np.median(err_ours) < 0.75 * np.median(err_plain)


def test_flip_twice_is_identity():
    b = np.array([[3.0, 1.6, 20.0, 1.5, 1.7, 4.2, 0.4], [-6.0, 1.2, 35.0, 1.7, 0.6, 0.8, -2.9]])
    assert np.allclose(flip_horizontal_box7(flip_horizontal_box7(b, K_KITTI, W), K_KITTI, W), b)
