"""Tracking labels, pose files and sidecars."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.data.kitti.labels import KittiFormatError
from plot_train.data.kitti.objects import KittiObject
from plot_train.data.kitti.poses import read_poses, write_poses
from plot_train.data.kitti.sidecar import read_sidecar, sidecar_path, write_sidecar
from plot_train.data.kitti.tracking import read_tracking_labels, write_tracking_labels
from plot_train.geometry.rotations import random_rotation


def test_real_tracking_labels_roundtrip_exactly(tracking_label_path, tmp_path):
    labels = read_tracking_labels(tracking_label_path)
    # First lines of sequence 0000: two DontCare (track -1), then Van track 0 at frame 0.
    first = labels[0]
    assert [t for t, _ in first[:3]] == [-1, -1, 0]
    van = first[2][1]
    assert van.type == "Van" and np.allclose(van.dims, [2.0, 1.823255, 4.433886])
    assert np.allclose(van.location, [-4.552284, 1.858523, 13.410495]) and van.ry == -2.115488
    out = tmp_path / "0000.txt"
    write_tracking_labels(out, labels)
    src = tracking_label_path.read_text().split("\n")
    dst = out.read_text().split("\n")
    assert [line.split() for line in src if line.strip()] == [line.split() for line in dst if line.strip()]


def test_tracking_score_column_and_errors(tmp_path):
    o = KittiObject("Car", 0, 0, 0.1, [1, 2, 3, 4], [1.5, 1.6, 4.0], [1, 2, 30], 0.2, score=0.75)
    write_tracking_labels(tmp_path / "s.txt", {3: [(7, o)], 1: [(2, o)]})
    back = read_tracking_labels(tmp_path / "s.txt")
    assert list(back) == [1, 3] and back[3][0][0] == 7 and back[3][0][1].score == 0.75
    bad = tmp_path / "label_02" / "0001.txt"
    bad.parent.mkdir()
    bad.write_text("0 1 Car 0 0 0.1 1 2 3 4 1.5 1.6 4.0 1 2 30\n")
    with pytest.raises(KittiFormatError, match=r"label_02/0001.txt line 1: expected 17 or 18 fields"):
        read_tracking_labels(bad)
    bad.write_text("\n0 one Car 0 0 0.1 1 2 3 4 1.5 1.6 4.0 1 2 30 0.2\n")
    with pytest.raises(KittiFormatError, match=r"line 2: field 'track_id' = 'one' is not a number"):
        read_tracking_labels(bad)


@settings(max_examples=20, deadline=None)
@given(st.integers(1, 8), st.integers(0, 10_000))
def test_poses_roundtrip(tmp_path_factory, n, seed):
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = random_rotation(rng, size=n)
    T[:, :3, 3] = rng.normal(scale=50, size=(n, 3))
    path = tmp_path_factory.mktemp("poses") / "00.txt"
    write_poses(path, T)
    assert np.allclose(read_poses(path), T, rtol=1e-8, atol=1e-8)
    write_poses(path, T[:, :3, :])  # (T, 3, 4) accepted too
    assert np.allclose(read_poses(path), T, rtol=1e-8, atol=1e-8)


def test_convention_poses_map_cam_t_to_cam_0(tmp_path):
    # Camera 1 m ahead of camera 0: a point at z = 5 in frame t is at z = 6 in frame 0.
    T = np.tile(np.eye(4), (2, 1, 1))
    T[1, 2, 3] = 1.0
    write_poses(tmp_path / "p.txt", T)
    P = read_poses(tmp_path / "p.txt")
    assert np.allclose(P[1] @ [0, 0, 5, 1], [0, 0, 6, 1])


def test_poses_errors(tmp_path):
    path = tmp_path / "poses" / "05.txt"
    path.parent.mkdir()
    path.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n")
    with pytest.raises(KittiFormatError, match=r"poses/05.txt line 2: expected 12 numbers"):
        read_poses(path)
    path.write_text("1 0 0 0 0 1 0 0 0 0 1 zz\n")
    with pytest.raises(KittiFormatError, match=r"line 1: field 'T\[2\]\[3\]' = 'zz'"):
        read_poses(path)
    with pytest.raises(ValueError, match="poses: expected shape"):
        write_poses(path, np.eye(4))
    path.write_text("\n")
    assert read_poses(path).shape == (0, 4, 4)


def test_sidecar_roundtrip(tmp_path):
    label = tmp_path / "label_2" / "000012.txt"
    assert sidecar_path(label).name == "000012.json"
    assert read_sidecar(label) is None
    write_sidecar(label, {"track_ids": np.array([3, -1, 7]), "provenance": {"source": "plot", "window": 4}})
    back = read_sidecar(label)
    assert back == {"version": 1, "track_ids": [3, -1, 7], "provenance": {"source": "plot", "window": 4}}
    sidecar_path(label).write_text('{"track_ids": [1,\n 2,,]}')
    with pytest.raises(KittiFormatError, match=r"000012.json line 2: not valid JSON"):
        read_sidecar(label)
    sidecar_path(label).write_text(json.dumps([1, 2]))
    with pytest.raises(KittiFormatError, match="expected a JSON object"):
        read_sidecar(label)
