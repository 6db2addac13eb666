"""KITTI calibration files: real fixtures, P2 offset, Velodyne -> rect, round trip, errors."""

import numpy as np
import pytest

from plot_train.data.kitti.calib import (
    KittiCalib,
    KittiFormatError,
    read_calib_file,
    rect_to_image,
    rect_to_velo,
    velo_to_rect,
    write_calib_file,
)


def test_real_object_calib(object_calib_path):
    c = read_calib_file(object_calib_path)
    # Values copied from the file's P2 line (KITTI object training frame 000000).
    assert np.allclose(c.K, [[707.0493, 0, 604.0814], [0, 707.0493, 180.5066], [0, 0, 1]])
    assert c.P2[0, 3] == pytest.approx(45.75831)
    # t = K^-1 P2[:, 3]: tz = 4.981016e-3, tx = (45.75831 - 604.0814 tz) / fx ~ 0.0605 m.
    assert np.allclose(c.p2_offset, [(45.75831 - 604.0814 * 4.981016e-3) / 707.0493,
                                     (-0.3454157 - 180.5066 * 4.981016e-3) / 707.0493, 4.981016e-3])
    assert 0.05 < c.p2_offset[0] < 0.07
    assert c.Tr_imu_to_velo is not None and c.R0_rect.shape == (3, 3)
    assert np.isclose(np.linalg.det(c.R0_rect), 1.0, atol=1e-5)


def test_real_tracking_calib_aliases(tracking_calib_path):
    # This file writes "R_rect", "Tr_velo_cam", "Tr_imu_velo" without colons.
    c = read_calib_file(tracking_calib_path)
    assert c.R0_rect[0, 0] == pytest.approx(0.9999239) and c.Tr_velo_to_cam[2, 3] == pytest.approx(-0.2717806)
    assert c.Tr_imu_to_velo is not None and c.K[0, 0] == pytest.approx(721.5377)


def test_convention_velo_to_rect(object_calib_path):
    c = read_calib_file(object_calib_path)
    # Velodyne: x forward, y left, z up. Tr_velo_to_cam's translation (-0.02, -0.06, -0.33)
    # puts the LiDAR 6 cm above (y < 0) and 33 cm behind camera 0, so a point 10 m ahead of
    # the LiDAR at its height lies ~9.7 m down the optical axis, slightly above it.
    p = velo_to_rect(np.array([[10.0, 0.0, 0.0], [10.0, 1.0, 0.0], [10.0, 0.0, 1.0]]), c)
    assert 9.5 < p[0, 2] < 10.5 and abs(p[0, 0]) < 0.2 and -0.2 < p[0, 1] < 0.0
    assert p[1, 0] < p[0, 0] - 0.9  # velodyne +y (left) -> camera -x
    assert p[2, 1] < p[0, 1] - 0.9  # velodyne +z (up) -> camera -y
    # Definition: x_rect = R0_rect @ (Tr_velo_to_cam @ [x; 1]).
    x = np.array([5.0, -2.0, 0.3])
    assert np.allclose(p[0], c.R0_rect @ (c.Tr_velo_to_cam @ np.r_[10.0, 0, 0, 1]))
    assert np.allclose(velo_to_rect(x[None], c)[0], c.R0_rect @ (c.Tr_velo_to_cam @ np.r_[x, 1]))
    assert np.allclose(rect_to_velo(velo_to_rect(x[None], c), c)[0], x)
    # Extra columns (reflectance) are ignored.
    assert np.allclose(velo_to_rect(np.array([[5.0, -2.0, 0.3, 0.7]]), c), velo_to_rect(x[None], c))


def test_rect_to_image_equals_p2(object_calib_path):
    c = read_calib_file(object_calib_path)
    X = np.random.default_rng(0).normal(size=(20, 3)) * [5, 1, 5] + [0, 1, 25]
    hom = np.c_[X, np.ones(20)] @ c.P2.T
    uv, _ = rect_to_image(X, c)
    assert np.allclose(uv, hom[:, :2] / hom[:, 2:], atol=1e-9)


def test_calib_roundtrip(tmp_path, object_calib_path):
    c = read_calib_file(object_calib_path)
    out = tmp_path / "calib" / "000000.txt"
    write_calib_file(out, c)
    d = read_calib_file(out)
    for name in ("P0", "P1", "P2", "P3", "R0_rect", "Tr_velo_to_cam", "Tr_imu_to_velo"):
        assert np.allclose(getattr(d, name), getattr(c, name), rtol=1e-12, atol=0)
    assert [p.name for p in out.parent.iterdir()] == ["000000.txt"]  # no temp file left


def test_synthetic_calib_without_imu(tmp_path):
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    P = np.c_[K, np.zeros(3)]
    c = KittiCalib(P0=P, P1=P, P2=P, P3=P, R0_rect=np.eye(3), Tr_velo_to_cam=np.eye(3, 4))
    write_calib_file(tmp_path / "c.txt", c)
    d = read_calib_file(tmp_path / "c.txt")
    assert d.Tr_imu_to_velo is None and np.allclose(d.p2_offset, 0)


def _write(tmp_path, text):
    path = tmp_path / "calib" / "000007.txt"
    path.parent.mkdir(exist_ok=True)
    path.write_text(text)
    return path


GOOD = ("P0: " + " ".join(["1"] * 12) + "\nP1: " + " ".join(["1"] * 12) +
        "\nP2: 700 0 600 45 0 700 180 0 0 0 1 0\nP3: " + " ".join(["1"] * 12) +
        "\nR0_rect: 1 0 0 0 1 0 0 0 1\nTr_velo_to_cam: " + " ".join(["0"] * 12) + "\n")


def test_calib_errors_name_file_line_field(tmp_path):
    path = _write(tmp_path, GOOD.replace("R0_rect: 1 0 0 0 1 0 0 0 1", "R0_rect: 1 0 0 0 1 0 0 0"))
    with pytest.raises(KittiFormatError, match=r"calib/000007.txt line 5: field 'R0_rect' has 8 numbers, expected 9"):
        read_calib_file(path)
    path = _write(tmp_path, GOOD.replace("P2: 700 0 600 45", "P2: 700 0 x600 45"))
    with pytest.raises(KittiFormatError, match=r"line 3: field 'P2\[2\]' = 'x600' is not a number"):
        read_calib_file(path)
    path = _write(tmp_path, GOOD.replace("P2:", "Q2:"))
    with pytest.raises(KittiFormatError, match=r"000007.txt: field 'P2' missing"):
        read_calib_file(path)
    with pytest.raises(FileNotFoundError, match="nope.txt"):
        read_calib_file(tmp_path / "nope.txt")
    assert read_calib_file(_write(tmp_path, GOOD)).K[0, 2] == 600
