"""The lidar depth backend: exact projection of known points, nearest wins, the real clip."""

import os
from pathlib import Path

import numpy as np
import pytest

from plot_train.data.frames import Frame
from plot_train.data.loaders.velodyne import read_velodyne_bin, scan_to_depth
from plot_train.perception.lidar import LidarDepth
from plot_train.perception.protocols import DepthEstimator

# Velodyne (x fwd, y left, z up) -> camera (x right, y down, z fwd), camera 0.3 m behind the sensor.
VELO_TO_CAM = np.array([[0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, -0.3], [0, 0, 0, 1]], float)
K = np.array([[100.0, 0, 40], [0, 100, 30], [0, 0, 1]])


def write_scan(path, pts):
    np.c_[pts, np.zeros(len(pts))].astype(np.float32).tofile(path)


def test_known_points_land_on_their_pixels_nearest_wins(tmp_path):
    # Camera point (X, Y, Z) is Velodyne (Z + 0.3, -X, -Y); pixel u = 40 + 100 X / Z, v = 30 + 100 Y / Z.
    cam = np.array([[0.0, 0.0, 10.0], [1.0, 0.5, 5.0], [2.0, 1.0, 10.0], [0.0, 0.0, 20.0], [0, 0, -3.0]])
    velo = np.c_[cam[:, 2] + 0.3, -cam[:, 0], -cam[:, 1]]
    write_scan(tmp_path / "0.bin", velo)
    est = LidarDepth(scans={("s", 0): tmp_path / "0.bin"}, velo_to_cam=VELO_TO_CAM)
    assert isinstance(est, DepthEstimator) and est.name == "lidar"
    frame = Frame(image=np.zeros((60, 80, 3), np.uint8), K=K, key=("s", 0))
    d = est.estimate(frame).depth
    assert d.dtype == np.float32 and d.shape == (60, 80)
    # (1, .5, 5) and (2, 1, 10) both hit pixel (60, 40): the nearer (5 m) wins; (0,0,20) hides behind (0,0,10).
    assert d[30, 40] == pytest.approx(10.0) and d[40, 60] == pytest.approx(5.0)
    assert (d > 0).sum() == 2  # the point behind the camera is dropped
    with pytest.raises(KeyError, match=r"\('s', 1\)"):
        est.estimate(Frame(image=frame.image, K=K, key=("s", 1)))
    empty = LidarDepth(scans={}, velo_to_cam=VELO_TO_CAM, missing="empty").estimate(frame).depth
    assert not empty.any()


def test_scaled_intrinsics_give_matching_depth():
    # One point per low-resolution pixel (u + 1/4, v + 1/4), random depth; at twice the resolution
    # with K' = 2 K, c' = 2 c + 0.5 (pixel centres at integers) it lands on pixel (2u + 1, 2v + 1)
    # with the same depth.
    rng = np.random.default_rng(0)
    vs, us = np.meshgrid(np.arange(2, 58, 3), np.arange(2, 78, 3), indexing="ij")
    z = rng.uniform(4, 30, us.size)
    # A quarter pixel off the low-resolution centres, so neither resolution rounds a tie.
    cam = np.c_[(us.ravel() + 0.25 - 40) / 100 * z, (vs.ravel() + 0.25 - 30) / 100 * z, z]
    velo = np.c_[cam[:, 2] + 0.3, -cam[:, 0], -cam[:, 1]]
    full = scan_to_depth(velo, VELO_TO_CAM, K, 60, 80)
    K2 = K.copy()
    K2[:2] *= 2
    K2[0, 2], K2[1, 2] = 80.5, 60.5
    double = scan_to_depth(velo, VELO_TO_CAM, K2, 120, 160)
    assert np.allclose(full[vs, us], z.reshape(vs.shape), rtol=1e-6)
    assert np.allclose(double[2 * vs + 1, 2 * us + 1], z.reshape(vs.shape), rtol=1e-6)
    assert (full > 0).sum() == (double > 0).sum() == us.size


def _shared_data():
    env = os.environ.get("PLOT_TRAIN_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared" / "data"


@pytest.mark.realdata
def test_real_clip_depth_is_metric_and_sparse():
    clip = _shared_data() / "kitti_raw_clip"
    if not clip.is_dir():
        pytest.skip(f"shared KITTI raw clip not found at {clip} (set PLOT_TRAIN_SHARED_DATA)")
    from plot_train.data.loaders.kitti_raw import load_kitti_raw

    seq = load_kitti_raw(clip)[0]
    est = LidarDepth.from_sequences([seq])
    frame = seq.frame(0)
    d = est.estimate(frame).depth
    valid = d > 0
    assert 0.02 < valid.mean() < 0.2  # sparse
    # Every depth equals the w of the devkit projection of some point of the scan (exact metric depth).
    pts = read_velodyne_bin(seq.records[0].lidar_path)[:, :3].astype(np.float64)
    w = (pts @ seq.velo_to_cam[:3, :3].T + seq.velo_to_cam[:3, 3])[:, 2]
    assert np.isin(np.round(d[valid], 3), np.round(w.astype(np.float32), 3)).mean() > 0.99
    # The road just ahead (bottom-centre of the image) is a few metres away, the sky region has none.
    assert 3.0 < np.median(d[340:375, 500:700][d[340:375, 500:700] > 0]) < 12.0
    assert not valid[:20].any()
