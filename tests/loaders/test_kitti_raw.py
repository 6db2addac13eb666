"""KITTI raw drives: the real 40-frame clip and written fixtures (timestamps, OXTS poses, errors)."""

import numpy as np
import pytest

from plot_train.data.loaders import FileFormatError, sequence_windows
from plot_train.data.loaders.kitti_raw import find_raw_drives, load_kitti_raw, load_kitti_raw_drive
from plot_train.data.loaders.velodyne import read_velodyne_bin, scan_to_depth

from ._fixtures import (
    P_RECT_02,
    R_RECT_00,
    VELO_R,
    VELO_T,
    image_tag,
    oxts_straight,
    shared_data,
    write_raw_day,
    write_raw_drive,
)

CLIP = shared_data() / "kitti_raw_clip"


@pytest.fixture
def clip():
    if not CLIP.is_dir():
        pytest.skip(f"shared KITTI raw clip not found at {CLIP} (set PLOT_TRAIN_SHARED_DATA)")
    return load_kitti_raw(CLIP)[0]


@pytest.mark.realdata
def test_real_clip_indexes_frames_calibration_and_scans(clip):
    assert clip.name == "clip_sync" and len(clip) == 40
    assert clip.frame_ids == list(range(40))
    assert np.allclose(clip.records[0].K, P_RECT_02[:, :3], atol=1e-4)
    assert all(r.lidar_path is not None for r in clip.records)
    f = clip.frame(3)
    assert f.image.shape == (375, 1242, 3) and f.image.dtype == np.uint8 and f.key == ("clip_sync", 3)
    assert f.timestamp == pytest.approx(0.3)
    windows = list(sequence_windows(clip, size=20))
    assert [w.frame_ids[0] for w in windows] == [0, 20] and all(len(w) == 20 for w in windows)


@pytest.mark.realdata
def test_convention_velo_to_cam_projects_like_the_devkit_formula(clip):
    # Devkit (raw readme): [u w, v w, w] = P_rect_02 R_rect_00 Tr_velo_to_cam X. Our chain goes
    # through camera 2's own frame and K; it must give the same pixel and w (= depth) per point.
    pts = read_velodyne_bin(clip.records[0].lidar_path)[:, :3].astype(np.float64)
    R0 = np.eye(4)
    R0[:3, :3] = R_RECT_00
    Tr = np.eye(4)
    Tr[:3, :3], Tr[:3, 3] = VELO_R, VELO_T
    uvw = (P_RECT_02 @ R0 @ Tr @ np.c_[pts, np.ones(len(pts))].T).T
    cam = pts @ clip.velo_to_cam[:3, :3].T + clip.velo_to_cam[:3, 3]
    ours = cam @ clip.records[0].K.T
    front = uvw[:, 2] > 1
    assert np.allclose(ours[front, 2], uvw[front, 2], atol=1e-9)
    assert np.allclose(ours[front, :2] / ours[front, 2:], uvw[front, :2] / uvw[front, 2:], atol=1e-6)
    depth = scan_to_depth(pts, clip.velo_to_cam, clip.records[0].K, 375, 1242)
    assert (depth > 0).sum() > 10000  # the clip's scans are cropped to the camera's view


def test_fixture_drive_with_oxts_poses(tmp_path):
    day = tmp_path / "2011_09_26"
    write_raw_day(day)
    # Driving straight north (yaw pi/2) at 5 m/s: the IMU's x axis points north, so the camera
    # moves 0.5 m per frame along its own +z (forward).
    oxts = oxts_straight(6, speed=5.0, yaw=np.pi / 2)
    drive = write_raw_drive(day, "2011_09_26_drive_0001_sync", range(6), oxts=oxts)
    (drive / "image_02" / "timestamps.txt").write_text(
        "\n".join(f"2011-09-26 13:02:25.{100000000 * i + 5:09d}" for i in range(6)) + "\n")
    assert find_raw_drives(tmp_path) == [drive]
    seq = load_kitti_raw_drive(drive)
    assert [image_tag(f.image) for f in seq.frames(range(6))] == list(range(6))
    assert np.allclose([r.timestamp for r in seq.records], np.arange(6) * 0.1, atol=1e-6)
    assert seq.poses.shape == (6, 4, 4)
    assert np.allclose(seq.poses[0], np.eye(4), atol=1e-9)
    step = seq.poses[5][:3, 3] - seq.poses[0][:3, 3]
    # Camera forward axis (z) is ~ IMU x up to the calibration's small rotations.
    assert step[2] == pytest.approx(2.5, abs=0.03)
    assert np.linalg.norm(step) == pytest.approx(2.5, abs=1e-3)
    assert np.allclose(seq.poses[5][:3, :3], np.eye(3), atol=1e-6)


def test_missing_field_names_file_and_field(tmp_path):
    day = tmp_path / "2011_09_26"
    write_raw_day(day)
    write_raw_drive(day, "d_sync", range(2))
    c2c = day / "calib_cam_to_cam.txt"
    c2c.write_text(c2c.read_text().replace("P_rect_02", "P_rect_99"))
    with pytest.raises(FileFormatError, match=r"calib_cam_to_cam.txt.*P_rect_02"):
        load_kitti_raw_drive(day / "d_sync")
    write_raw_day(day)
    (day / "calib_velo_to_cam.txt").write_text("R: 1 0 0 0 1 0 0 0 1\nT: 0 0\n")
    with pytest.raises(FileFormatError, match=r"calib_velo_to_cam.txt.*'T'.*expected 3"):
        load_kitti_raw_drive(day / "d_sync")
    with pytest.raises(FileNotFoundError, match="KITTI raw drive"):
        load_kitti_raw_drive(day / "nope")
