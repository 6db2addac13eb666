"""KITTI-360 perspective camera 00 on a fixture written in the dataset's formats."""

import numpy as np
import pytest

from plot_train.data.loaders import FileFormatError, open_sequences
from plot_train.data.loaders.kitti360 import kitti360_split, load_kitti360_sequence
from plot_train.data.loaders.velodyne import scan_to_depth

from ._fixtures import fmt, frame_image, image_tag, write_png

SEQ = "2013_05_28_drive_0002_sync"
P = np.array([[552.8183, 0, 682.6605, 0], [0, 552.8183, 238.3256, 0], [0, 0, 1, 0]])
# Unrectified camera 00 -> Velodyne: camera z (forward) is Velodyne x, camera x (right) is -y,
# camera y (down) is -z, camera centre 0.5 m ahead of and 0.1 m below the Velodyne.
CAM_TO_VELO = np.array([[0, 0, 1, 0.5], [-1, 0, 0, 0], [0, -1, 0, -0.1]], float)


def write_kitti360(root, frames=range(4), posed=range(4)):
    (root / "calibration").mkdir(parents=True)
    (root / "calibration" / "perspective.txt").write_text(
        f"S_rect_00: 1.408000e+03 3.760000e+02\nR_rect_00: {fmt(np.eye(3))}\nP_rect_00: {fmt(P)}\n"
        f"R_rect_01: {fmt(np.eye(3))}\nP_rect_01: {fmt(P)}\n")
    (root / "calibration" / "calib_cam_to_velo.txt").write_text(fmt(CAM_TO_VELO) + "\n")
    for i in frames:
        write_png(root / "data_2d_raw" / SEQ / "image_00" / "data_rect" / f"{i:010d}.png", frame_image(i + 7))
    lines = []
    for i in posed:
        T = np.eye(4)
        T[:3, 3] = (100.0, 200.0 + 2.0 * i, 5.0)  # 2 m per frame along world y
        lines.append(f"{i} " + fmt(T))
    pose_dir = root / "data_poses" / SEQ
    pose_dir.mkdir(parents=True)
    (pose_dir / "cam0_to_world.txt").write_text("\n".join(lines) + "\n")


def test_split_protocol():
    assert kitti360_split("train") == tuple(f"2013_05_28_drive_{s}_sync" for s in ("0000", "0002", "0004", "0005",
                                                                                   "0006", "0009"))
    assert kitti360_split("test") == ("2013_05_28_drive_0010_sync",)


def test_sequence_frames_poses_and_lidar_chain(tmp_path):
    write_kitti360(tmp_path)
    seq = open_sequences("kitti360", tmp_path, sequences=["0002"])[0]
    assert seq.name == SEQ and seq.frame_ids == [0, 1, 2, 3]
    assert [image_tag(f.image) for f in seq.frames(range(4))] == [7, 8, 9, 10]
    assert np.allclose(seq.records[0].K, P[:, :3])
    assert np.allclose(seq.poses[3][:3, 3], [0, 6.0, 0]) and np.allclose(seq.poses[0], np.eye(4))
    # A Velodyne point 10 m straight ahead of the camera: (10.5, 0, -0.1) -> principal point, depth 10.
    depth = scan_to_depth(np.array([[10.5, 0.0, -0.1]]), seq.velo_to_cam, seq.records[0].K, 376, 1408)
    v, u = np.argwhere(depth > 0)[0]
    assert (u, v) == (683, 238) and depth[v, u] == pytest.approx(10.0)


def test_partial_poses_and_errors(tmp_path):
    write_kitti360(tmp_path, frames=range(4), posed=[1, 2])
    seq = load_kitti360_sequence(tmp_path, 2)
    assert seq.poses is None and sorted(seq.meta["cam0_to_world"]) == [1, 2]
    (tmp_path / "data_poses" / SEQ / "cam0_to_world.txt").write_text("0 1 2 3\n")
    with pytest.raises(FileFormatError, match=r"cam0_to_world.txt.*line 1"):
        load_kitti360_sequence(tmp_path, 2)
    (tmp_path / "calibration" / "perspective.txt").write_text("S_rect_00: 1 2\n")
    with pytest.raises(FileFormatError, match=r"perspective.txt.*P_rect_00.*missing"):
        load_kitti360_sequence(tmp_path, 2)
    with pytest.raises(FileNotFoundError, match="drive_0000"):
        write_kitti360(tmp_path / "b")
        load_kitti360_sequence(tmp_path / "b", 0)
