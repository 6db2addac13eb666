"""KITTI tracking: real labels / OXTS / calibration from the shared sample, images from a fixture."""

import shutil

import numpy as np
import pytest

from plot_train.data.loaders import FileFormatError, open_sequences
from plot_train.data.loaders.kitti_tracking import (
    list_tracking_sequences,
    load_kitti_tracking_sequence,
    read_sequence_labels,
    tracking_poses,
)
from plot_train.data.loaders.oxts import read_oxts_lines

from ._fixtures import frame_image, image_tag, shared_data, write_png

TRACKING = shared_data() / "kitti_tracking"


@pytest.fixture
def tracking():
    if not TRACKING.is_dir():
        pytest.skip(f"shared KITTI tracking sample not found at {TRACKING} (set PLOT_TRAIN_SHARED_DATA)")
    return TRACKING


@pytest.mark.realdata
def test_real_poses_follow_the_oxts_speed(tracking):
    assert list_tracking_sequences(tracking)[:2] == ["0000", "0001"] and len(list_tracking_sequences(tracking)) == 21
    poses = tracking_poses(tracking, 0)
    oxts = read_oxts_lines(tracking / "training" / "oxts" / "0000.txt")
    assert poses.shape == (len(oxts), 4, 4)
    # Independent check: distance travelled between frames (10 Hz) against the logged forward
    # speed vf (m/s, field 8), integrated with the trapezoid rule. GPS noise: 5 % on the total.
    steps = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    speed = oxts[:, 8]
    expected = 0.05 * (speed[1:] + speed[:-1])
    assert steps.sum() == pytest.approx(expected.sum(), rel=0.05)
    # The car drives forward: the camera moves along its +z, barely along y (up/down).
    d = poses[10][:3, 3]
    assert d[2] > 0.9 * np.linalg.norm(d) and abs(d[1]) < 0.1 * np.linalg.norm(d)


@pytest.mark.realdata
def test_real_labels_keep_track_ids(tracking):
    labels = read_sequence_labels(tracking, "0000")
    first = labels[0]
    ids = [tid for tid, o in first if o.type != "DontCare"]
    assert 0 in ids
    van = next(o for tid, o in first if tid == 0)
    assert van.type == "Van" and np.allclose(van.dims, [2.0, 1.823255, 4.433886])
    # Track 0 persists over consecutive frames with one id.
    assert all(any(tid == 0 for tid, _ in labels[f]) for f in range(5))


@pytest.mark.realdata
def test_sequence_with_images_from_a_fixture(tracking, tmp_path):
    root = tmp_path / "tracking" / "training"
    for sub in ("calib", "oxts", "label_02"):
        (root / sub).mkdir(parents=True)
        shutil.copy(tracking / "training" / sub / "0003.txt", root / sub / "0003.txt")
    for i in range(5):
        write_png(root / "image_02" / "0003" / f"{i:06d}.png", frame_image(100 + i))
    seq = open_sequences("kitti-tracking", tmp_path / "tracking")[0]
    assert seq.name == "0003" and seq.frame_ids == [0, 1, 2, 3, 4]
    assert np.allclose(seq.poses, tracking_poses(tracking, 3)[:5])
    assert np.allclose(seq.records[0].K[0, 0], 721.5377)
    w = seq.window(1, 4)
    assert [image_tag(f.image) for f in w.frames] == [101, 102, 103] and w.frames[0].key == ("0003", 1)
    # A calibration without the P2 line is an error that names the file and the field.
    calib = root / "calib" / "0003.txt"
    calib.write_text("\n".join(line for line in calib.read_text().splitlines() if not line.startswith("P2")))
    with pytest.raises(FileFormatError, match=r"0003.txt.*P2"):
        load_kitti_tracking_sequence(tmp_path / "tracking", 3)
