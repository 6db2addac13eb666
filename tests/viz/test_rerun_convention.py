"""Box conversion KITTI label_2 -> rerun Boxes3D, cloud placement, record checks and the lazy import.

Nothing here needs rerun-sdk: the conversions are plain numpy, and the import test checks that the
package never imports rerun unless a recording is asked for.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from plot_train.data.kitti.objects import KittiObject
from plot_train.plot.command_view import cloud_reference, read_labels
from plot_train.plot.rerun_recording import WindowRecord, box_label, boxes_in_reference

ROOT = Path(__file__).resolve().parents[2]


def _pose(yaw: float, t=(0.0, 0.0, 0.0), scale: float = 1.0) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = scale * np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    T[:3, 3] = t
    return T


def _car(x, y, z, ry, dims=(1.5, 1.6, 4.0)) -> KittiObject:
    return KittiObject("Car", dims=np.array(dims), location=np.array([x, y, z]), ry=ry)


def test_convention_box_centre_sizes_and_rotation_by_hand():
    """Car at bottom centre (2, 1.5, 10), h w l = 1.5 1.6 4, heading +z (ry = -pi/2), seen from a camera
    that is turned +90 deg about y and 1 m right, 5 m ahead of the reference camera:
    centre in camera t = (2, 1.5 - 0.75, 10) = (2, 0.75, 10); R_y(90) maps it to (10, 0.75, -2), plus the
    offset (1, 0, 5): (11, 0.75, 3). Half sizes (l/2, h/2, w/2) = (2, 0.75, 0.8). Rotation
    R_y(90) R_y(-90) = I: quaternion (0, 0, 0, 1)."""
    b = boxes_in_reference([_car(2, 1.5, 10, -np.pi / 2)], _pose(np.pi / 2, (1, 0, 5)))
    np.testing.assert_allclose(b.centres, [[11.0, 0.75, 3.0]], atol=1e-12)
    np.testing.assert_allclose(b.half_sizes, [[2.0, 0.75, 0.8]], atol=1e-12)
    np.testing.assert_allclose(np.abs(b.quaternions), [[0, 0, 0, 1]], atol=1e-12)


def test_convention_quaternion_is_the_kitti_yaw():
    """ry = pi/2 in the reference camera: a rotation of +90 deg about +y, quaternion (0, sin 45, 0, cos 45);
    its object x axis (the length, the heading) points along camera -z: R_y(ry) (1, 0, 0) = (cos, 0, -sin)."""
    from scipy.spatial.transform import Rotation

    b = boxes_in_reference([_car(0, 1, 8, np.pi / 2)], np.eye(4))
    q = b.quaternions[0] * np.sign(b.quaternions[0][3])
    np.testing.assert_allclose(q, [0, np.sqrt(0.5), 0, np.sqrt(0.5)], atol=1e-12)
    np.testing.assert_allclose(Rotation.from_quat(q).apply([1, 0, 0]), [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(b.centres, [[0, 0.25, 8]], atol=1e-12)


def test_similarity_pose_scales_centres_and_sizes():
    """A Sim(3) cam_to_ref with scale 2 (depth scale drift) doubles positions and sizes, not the rotation."""
    b = boxes_in_reference([_car(1, 2, 6, 0.0, dims=(2, 2, 4))], _pose(0.0, scale=2.0))
    np.testing.assert_allclose(b.centres, [[2, 2, 12]], atol=1e-12)  # centre (1, 1, 6) times 2
    np.testing.assert_allclose(b.half_sizes, [[4, 2, 2]], atol=1e-12)
    np.testing.assert_allclose(np.abs(b.quaternions), [[0, 0, 0, 1]], atol=1e-12)
    assert boxes_in_reference([], np.eye(4)).centres.shape == (0, 3)


def test_box_label_reads_class_track_motion_flags():
    assert box_label(_car(0, 0, 5, 0), 3, "moving", ["recovered"]) == "Car #3 moving recovered"


def test_window_record_length_rule_names_the_field():
    with pytest.raises(ValueError, match="track_ids has 1 entries for 2 frames"):
        WindowRecord("w", "s", ["0", "1"], np.eye(3), np.tile(np.eye(4), (2, 1, 1)), [None, None], [[], []],
                     [[]], [[], []], [[], []])


def _static_scene():
    """Camera moving 1 m/frame forward over 6 frames; a parked car 10 m ahead of the first camera
    (camera t sees it at z = 10 - t); a fused cloud filling the car's box, in camera 2's frame."""
    cam_to_ref = np.stack([_pose(0.0, (0, 0, t)) for t in range(6)])
    rng = np.random.default_rng(0)
    local = rng.uniform([-2, -1.5, -0.8], [2, 0, 0.8], (300, 3))  # inside l x h x w about the bottom centre
    cloud_in_cam2 = local + [0, 1.5, 8.0]
    return cam_to_ref, cloud_in_cam2


def test_cloud_reference_finds_the_frame_the_cloud_was_fused_in():
    """Boxes on every frame: only in camera 2 does the cloud fill the box of that frame (elsewhere it is
    shifted by the camera's 1 m per frame, more than the box's half width 0.8 m along z)."""
    cam_to_ref, cloud = _static_scene()
    objects = [[_car(0, 1.5, 10 - t, 0.0)] for t in range(6)]
    assert cloud_reference(cloud, 7, objects, [[7]] * 6, cam_to_ref) == 2
    assert cloud_reference(cloud, 8, objects, [[7]] * 6, cam_to_ref) is None  # no box of track 8


def test_cloud_reference_with_the_keyframe_box_alone():
    """A keyframe window: only frame 4 has the box (z = 6 in camera 4). The cloud, in camera 2, lands in
    it when moved with camera 2's pose: cam_to_ref[2] p = world, inverse of cam_to_ref[4] -> camera 4."""
    cam_to_ref, cloud = _static_scene()
    objects = [[] for _ in range(6)]
    objects[4] = [_car(0, 1.5, 6.0, 0.0)]
    ids = [[] for _ in range(6)]
    ids[4] = [1]
    assert cloud_reference(cloud, 1, objects, ids, cam_to_ref) == 2


def test_read_labels_checks_the_sidecar_against_the_file(tmp_path):
    from plot_train.data.kitti.labels import write_label_file
    from plot_train.data.kitti.sidecar import write_sidecar

    path = tmp_path / "000001.txt"
    write_label_file(path, [_car(0, 1, 9, 0.1), _car(3, 1, 20, 0.2)])
    write_sidecar(path, {"track_ids": [4, 9], "motion": ["static", "moving"], "flags": [[], ["recovered"]]})
    objs, ids, motion, flags = read_labels(path)
    assert ids == [4, 9] and motion == ["static", "moving"] and flags == [[], ["recovered"]]
    assert read_labels(tmp_path / "000002.txt") == ([], [], [], [])
    write_sidecar(path, {"track_ids": [4]})
    with pytest.raises(ValueError, match=r"000001\.json: 'track_ids' has 1 entries for 2 label lines"):
        read_labels(path)


def test_nothing_imports_rerun_unless_asked():
    """Importing the label and view command modules (and building the whole command line) leaves
    rerun out of sys.modules: the viz extra is optional."""
    code = ("import sys, plot_train, plot_train.plot.command, plot_train.plot.command_view, "
            "plot_train.plot.rerun_recording, plot_train.cli\n"
            "plot_train.cli.build_parser()\n"
            "bad = sorted(m for m in sys.modules if m == 'rerun' or m.startswith(('rerun.', 'rerun_bindings')))\n"
            "assert not bad, bad\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr


def test_missing_rerun_names_the_extra(monkeypatch, tmp_path):
    from plot_train.plot.rerun_recording import open_recorder

    assert open_recorder(None) is None
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun -> ImportError
    with pytest.raises(SystemExit, match=r"plot-train\[viz\]"):
        open_recorder(tmp_path / "x.rrd")


def test_kitti_object_truth_moves_into_the_image_camera(tmp_path):
    """KITTI object ground truth is in rectified camera 0; the image (and PLOT's labels) is camera 2's,
    x_cam2 = x_rect + K^-1 P2[:, 3]. With fx = 700 and P2[:, 3] = (42, 0, 0) (700 * 0.06 m) a car at
    x = 1.00 appears at x = 1.06, only on the keyframe; DontCare is left out."""
    from plot_train.data.frames import Frame, Window
    from plot_train.data.kitti.labels import write_label_file
    from plot_train.plot.rerun_recording import truth_for_window

    write_label_file(tmp_path / "training" / "label_2" / "000042.txt",
                     [_car(1.0, 1.6, 12.0, 0.3), KittiObject("DontCare", bbox=np.array([0, 0, 5, 5]))])
    K = np.array([[700.0, 0, 600], [0, 700, 180], [0, 0, 1]])
    frames = [Frame(np.zeros((4, 4, 3), np.uint8), K, ("2011_09_26_drive_0001_sync", i),
                    p2_offset=np.array([42.0, 0.0, 0.0])) for i in range(3)]
    truth = truth_for_window(tmp_path, Window("drive", frames, keyframe=1), "000042")
    assert [len(t) for t in truth] == [0, 1, 0]
    np.testing.assert_allclose(truth[1][0].location, [1.06, 1.6, 12.0], atol=1e-12)
    assert truth_for_window(tmp_path, Window("drive", frames, keyframe=1), "000043") is None
