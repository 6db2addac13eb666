"""The horizontal flip of labels and P2 (plot_train.data.kitti.flip): hand-derived values.

Calibration of the hand cases: fu = fv = 700, cu = 600, cv = 180 px, camera-2 offset
t = (0.06, 0, 0.002) m, so P2 = K [I | t] has last column K t = (700 * 0.06 + 600 * 0.002,
180 * 0.002, 0.002) = (43.2, 0.36, 0.002); the image is W = 1242 px wide (W - 1 = 1241).
"""

from __future__ import annotations

import numpy as np
import pytest

from plot_train.data.kitti.flip import flip_object, flip_P2
from plot_train.data.kitti.objects import KittiObject
from plot_train.geometry.boxes import box_corners, ry_to_alpha
from plot_train.geometry.rotations import wrap_angle

W = 1242
P2_HAND = np.array([[700.0, 0.0, 600.0, 43.2], [0.0, 700.0, 180.0, 0.36], [0.0, 0.0, 1.0, 0.002]])


def project(P2: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(N, 3) rect-frame points -> (N, 2) pixels through a (3, 4) projection."""
    h = np.c_[X, np.ones(len(X))] @ P2.T
    return h[:, :2] / h[:, 2:]


def box_2d(P2: np.ndarray, o: KittiObject) -> np.ndarray:
    uv = project(P2, box_corners(o.location, o.dims, np.array(o.ry)))
    return np.r_[uv.min(0), uv.max(0)]


def test_convention_flip_P2_principal_point_and_offset():
    # cu -> 1241 - 600 = 641; P2'[0, 3] = 1241 * 0.002 - 43.2 = -40.718 (t' = (-0.06, 0, 0.002));
    # fu, fv, cv and the second and third rows unchanged.
    expected = np.array([[700.0, 0.0, 641.0, -40.718], [0.0, 700.0, 180.0, 0.36], [0.0, 0.0, 1.0, 0.002]])
    np.testing.assert_allclose(flip_P2(P2_HAND, W), expected, rtol=0, atol=1e-12)
    # X = (2, 1, 20): u = (1400 + 12000 + 43.2) / 20.002 = 672.0928 px; the mirrored point
    # (-2, 1, 20) through P2': u' = (-1400 + 12820 - 40.718) / 20.002 = 568.9072 = 1241 - u.
    u = project(P2_HAND, np.array([[2.0, 1.0, 20.0]]))[0]
    u_f = project(flip_P2(P2_HAND, W), np.array([[-2.0, 1.0, 20.0]]))[0]
    assert u[0] == pytest.approx(13443.2 / 20.002) and u_f[0] == pytest.approx(11379.282 / 20.002)
    np.testing.assert_allclose(u_f, [1241.0 - u[0], u[1]], rtol=0, atol=1e-9)


@pytest.mark.parametrize("ry, ry_flipped", [
    (0.4, np.pi - 0.4),
    (0.0, -np.pi),  # heading right -> heading left; pi itself wraps to -pi
    (-np.pi / 2, -np.pi / 2),  # driving away stays so
    (-2.9, 2.9 - np.pi),  # pi + 2.9 = 6.04 > pi: minus 2 pi
])
def test_convention_flip_object_fields(ry, ry_flipped):
    loc = np.array([3.0, 1.7, 20.0])
    alpha = float(ry_to_alpha(ry, loc[0], loc[2]))
    o = KittiObject("Car", 0.25, 1, alpha, [500, 170, 620, 230], [1.5, 1.6, 3.9], loc, ry, score=0.7)
    f = flip_object(o, W)
    assert f.ry == pytest.approx(ry_flipped, abs=1e-12) and -np.pi <= f.ry < np.pi
    assert f.alpha == pytest.approx(wrap_angle(np.pi - alpha), abs=1e-12) and -np.pi <= f.alpha < np.pi
    # alpha stays the observation angle of the mirrored box: ry' - atan2(-x, z) = pi - alpha
    assert abs(wrap_angle(ry_to_alpha(f.ry, f.location[0], f.location[2]) - f.alpha)) < 1e-12
    np.testing.assert_array_equal(f.location, [-3.0, 1.7, 20.0])
    np.testing.assert_array_equal(f.bbox, [1241 - 620, 170, 1241 - 500, 230])  # (621, 170, 741, 230)
    np.testing.assert_array_equal(f.dims, o.dims)
    assert (f.type, f.truncated, f.occluded, f.score) == ("Car", 0.25, 1, 0.7)
    assert o.ry == ry and o.location[0] == 3.0  # the input is not modified
    f.dims[0] = 9.0
    assert o.dims[0] == 1.5  # nor shared


def test_convention_flip_keeps_missing_3d_fields():
    dc = flip_object(KittiObject("DontCare", -1, -1, -10, [10, 20, 30, 40]), W)
    np.testing.assert_array_equal(dc.bbox, [1241 - 30, 20, 1241 - 10, 40])
    assert dc.alpha == -10 and dc.ry == -10 and dc.location[2] == -1000 and dc.dims[0] == -1
    no_alpha = flip_object(KittiObject("Car", 0, 0, -10, [1, 2, 3, 4], [1.5, 1.6, 3.9], [1.0, 1.6, 9.0], 0.3), W)
    assert no_alpha.alpha == -10 and no_alpha.ry == pytest.approx(np.pi - 0.3)


def _boxes(seed: int, n: int) -> list[KittiObject]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        loc = np.array([rng.uniform(-12, 12), rng.uniform(1.0, 2.0), rng.uniform(6, 60)])
        ry = float(rng.uniform(-np.pi, np.pi))
        out.append(KittiObject("Car", 0.0, 0, float(ry_to_alpha(ry, loc[0], loc[2])), [0, 0, 1, 1],
                               [1.5, 1.7, 4.2], loc, ry))
    return out


@pytest.mark.parametrize("P2", [P2_HAND, np.array([[721.5377, 0.0, 609.5593, 44.85728],  # KITTI 000000's P2
                                                   [0.0, 721.5377, 172.854, 0.2163791],
                                                   [0.0, 0.0, 1.0, 0.002745884]])])
def test_convention_flipped_box_projects_onto_the_flipped_2d_box(P2):
    """Exact for any principal point and camera offset (cu != (W - 1) / 2 in both)."""
    P2f = flip_P2(P2, W)
    for o in _boxes(0, 50):
        o.bbox = box_2d(P2, o)
        f = flip_object(o, W)
        np.testing.assert_allclose(box_2d(P2f, f), f.bbox, rtol=0, atol=1e-8)
        np.testing.assert_allclose(f.bbox, [1241 - o.bbox[2], o.bbox[1], 1241 - o.bbox[0], o.bbox[3]], atol=1e-9)


def test_flipping_twice_is_the_identity():
    for o in _boxes(1, 20):
        back = flip_object(flip_object(o, W), W)
        np.testing.assert_allclose(back.location, o.location, atol=0)
        assert abs(wrap_angle(back.ry - o.ry)) < 1e-12 and abs(wrap_angle(back.alpha - o.alpha)) < 1e-12
    np.testing.assert_allclose(flip_P2(flip_P2(P2_HAND, W), W), P2_HAND, atol=1e-12)
