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


def _matrix_xml(tag, M):
    rows, cols = M.shape
    return (f"<{tag} type_id=\"opencv-matrix\"><rows>{rows}</rows><cols>{cols}</cols><dt>f</dt>"
            f"<data>{' '.join(f'{v:.9f}' for v in M.ravel())}</data></{tag}>")


def _object_xml(i, label, sem, T, start, end, timestamp):
    unit = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    return (f"<object{i}><label>{label}</label><semanticId>{sem}</semanticId><instanceId>{i}</instanceId>"
            f"<start_frame>{start}</start_frame><end_frame>{end}</end_frame><timestamp>{timestamp}</timestamp>"
            f"<index>{i}</index>{_matrix_xml('transform', T)}{_matrix_xml('vertices', unit)}"
            f"{_matrix_xml('faces', np.zeros((12, 3)))}</object{i}>")


def test_xml_boxes_convert_to_kitti_conventions(tmp_path):
    from plot_train.data.loaders.kitti360_boxes import kitti360_labels, read_kitti360_boxes
    from plot_train.geometry.boxes import box_corners

    # World: z up. A car 10 m ahead, 2 m left, yaw 0.3 rad (turning left), l 4, w 1.8, h 1.5.
    yaw = 0.3
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    car = np.eye(4)
    car[:3, :3] = Rz @ np.diag([4.0, 1.8, 1.5])
    car[:3, 3] = (10.0, 2.0, 0.75)
    ped = np.eye(4)
    ped[:3, :3] = np.diag([0.8, 0.6, 1.7])
    ped[:3, 3] = (8.0, -1.0, 0.85)
    xml = ("<?xml version=\"1.0\"?><opencv_storage>" + _object_xml(1, "car", 13, car, 0, 5, -1)
           + _object_xml(2, "person", 11, ped, 0, 5, 3) + _object_xml(3, "building", 0, car, 0, 5, -1)
           + "</opencv_storage>")
    path = tmp_path / "2013_05_28_drive_0002_sync.xml"
    path.write_text(xml)
    boxes = read_kitti360_boxes(path)
    assert [b.name for b in boxes] == ["car", "person", "building"]
    # Camera 00 at height 1.5 m looking along world x: cam x = -world y, cam y = -world z, cam z = world x.
    c2w = np.eye(4)
    c2w[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
    c2w[:3, 3] = (0.0, 0.0, 1.5)
    labels = kitti360_labels(boxes, {2: c2w, 3: c2w}, [2, 3], P[:, :3], 1408, 376)
    assert [o.type for _, o in labels[2]] == ["Car"]  # the pedestrian is dynamic: only frame 3
    assert sorted(o.type for _, o in labels[3]) == ["Car", "Pedestrian"]
    obj = labels[2][0][1]
    assert np.allclose(obj.location, [-2.0, 1.5, 10.0], atol=1e-6)
    assert np.allclose(obj.dims, [1.5, 1.8, 4.0], atol=1e-6)
    assert obj.ry == pytest.approx(-np.pi / 2 - yaw, abs=1e-6)
    # Independent check: the KITTI corners of the converted box are the XML vertices in the camera.
    Vc = boxes[0].vertices_world @ np.linalg.inv(c2w)[:3, :3].T + np.linalg.inv(c2w)[:3, 3]
    corners = box_corners(obj.location[None], obj.dims[None], np.array([obj.ry]))[0]
    dist = np.linalg.norm(corners[:, None] - Vc[None], axis=2)
    assert np.allclose(dist.min(axis=1), 0, atol=1e-6)
    assert 0 <= obj.bbox[0] < obj.bbox[2] <= 1407 and obj.truncated == 0.0
    path.write_text("<opencv_storage><object1><transform><rows>4</rows><cols>4</cols><data>1 2</data>"
                    "</transform></object1></opencv_storage>")
    with pytest.raises(FileFormatError, match=r"drive_0002_sync.xml.*object1/transform"):
        read_kitti360_boxes(path)


def test_sequence_labels_through_the_loader(tmp_path):
    from plot_train.data.loaders.kitti360_boxes import sequence_labels

    write_kitti360(tmp_path)
    for i in range(4):  # full-size images: the label's 2D box is clipped to the image
        write_png(tmp_path / "data_2d_raw" / SEQ / "image_00" / "data_rect" / f"{i:010d}.png", frame_image(i, 1408, 376))
    # Realistic poses: camera 00 looks along world x (cam x = -world y, cam y = -world z), 1.5 m
    # above the ground, driving 2 m per frame along world x.
    lines = []
    for t in range(4):
        T = np.eye(4)
        T[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
        T[:3, 3] = (2.0 * t, 0.0, 1.5)
        lines.append(f"{t} " + fmt(T))
    (tmp_path / "data_poses" / SEQ / "cam0_to_world.txt").write_text("\n".join(lines) + "\n")
    car = np.eye(4)
    car[:3, :3] = np.diag([4.0, 1.8, 1.5])
    car[:3, 3] = (20.0, -1.0, 0.75)  # a parked car 20 m down the road, 1 m to the right
    d = tmp_path / "data_3d_bboxes" / "train"
    d.mkdir(parents=True)
    (d / f"{SEQ}.xml").write_text("<opencv_storage>" + _object_xml(1, "car", 13, car, 0, 3, -1) + "</opencv_storage>")
    seq = load_kitti360_sequence(tmp_path, 2)
    labels = sequence_labels(seq)
    for t in range(4):
        [(_, obj)] = labels[t]
        assert np.allclose(obj.location, [1.0, 1.5, 20.0 - 2.0 * t], atol=1e-6)
        assert obj.ry == pytest.approx(-np.pi / 2, abs=1e-6) or obj.ry == pytest.approx(np.pi / 2, abs=1e-6)
