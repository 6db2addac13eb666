"""KITTI object: the plain layout (real tiny sample) and keyframe windows via the devkit mapping."""

import numpy as np
import pytest

from plot_train.data.loaders import FileFormatError
from plot_train.data.loaders.kitti_object import KittiObjectAdjacent, KittiObjectSet, read_devkit_mapping

from ._fixtures import image_tag, shared_data, write_raw_day, write_raw_drive

DATA = shared_data()
# Focal length of P_rect_02 of each KITTI raw recording day (the devkit's calibration files).
DAY_FOCAL = {"2011_09_26": 721.5377, "2011_09_28": 707.0493, "2011_09_29": 718.3351, "2011_09_30": 707.0493,
             "2011_10_03": 718.856}


@pytest.fixture
def mapping_dir():
    d = DATA / "kitti_object_labels" / "mapping"
    if not d.is_dir():
        pytest.skip(f"shared KITTI devkit mapping not found at {d} (set PLOT_TRAIN_SHARED_DATA)")
    return d


@pytest.mark.realdata
def test_real_mapping_agrees_with_object_calibration(mapping_dir):
    refs = read_devkit_mapping(mapping_dir / "train_mapping.txt", mapping_dir / "train_rand.txt")
    assert len(refs) == 7481
    tiny = DATA / "kitti_object_tiny"
    if not tiny.is_dir():
        pytest.skip(f"shared KITTI object sample not found at {tiny}")
    objs = KittiObjectSet(tiny)
    assert objs.indices == list(range(30))
    # Independent check of the permutation: each object frame's own calibration has the focal
    # length of the raw day the mapping sends it to.
    for i in objs.indices:
        assert objs.calib(i).K[0, 0] == pytest.approx(DAY_FOCAL[refs[i].date], abs=1e-3), i
    f = objs.frame(0)
    assert f.key == ("training", 0) and f.image.shape[2] == 3 and objs.window(0).keyframe == 0


def test_adjacent_windows_from_a_raw_tree(tmp_path):
    raw = tmp_path / "raw"
    day = raw / "2011_09_26"
    write_raw_day(day)
    write_raw_drive(day, "2011_09_26_drive_0005_sync", range(30), tag_base=0)
    write_raw_drive(day, "2011_09_26_drive_0009_sync", range(12), tag_base=1000)
    mp = tmp_path / "train_mapping.txt"
    mp.write_text("2011_09_26 2011_09_26_drive_0005_sync 0000000015\n"
                  "2011_09_26 2011_09_26_drive_0009_sync 0000000001\n"
                  "2011_09_26 2011_09_26_drive_0005_sync 0000000029\n")
    rp = tmp_path / "train_rand.txt"
    rp.write_text("2,3,1\n")  # object 0 -> line 2, object 1 -> line 3, object 2 -> line 1
    loader = KittiObjectAdjacent(raw_root=raw, mapping_path=mp, rand_path=rp, size=5)
    w0 = loader.window(0)  # drive 0009 frame 1: clamped at the drive's start -> frames 0..4
    assert w0.sequence == "2011_09_26_drive_0009_sync" and w0.frame_ids == [0, 1, 2, 3, 4] and w0.keyframe == 1
    assert [image_tag(f.image) for f in w0.frames] == [1000, 1001, 1002, 1003, 1004]
    w1 = loader.window(1)  # drive 0005 frame 29, the last: clamped at the end -> 25..29
    assert w1.frame_ids == [25, 26, 27, 28, 29] and w1.keyframe == 4
    w2 = loader.window(2)  # drive 0005 frame 15, centred
    assert w2.frame_ids == [13, 14, 15, 16, 17] and w2.frames[w2.keyframe].key == ("2011_09_26_drive_0005_sync", 15)
    assert np.allclose(w2.frames[0].K[0, 0], 721.5377)


def test_mapping_errors_name_file_and_entry(tmp_path):
    mp = tmp_path / "train_mapping.txt"
    mp.write_text("2011_09_26 2011_09_26_drive_0005_sync 0000000015\n")
    rp = tmp_path / "train_rand.txt"
    rp.write_text("1,2\n")
    with pytest.raises(FileFormatError, match=r"train_rand.txt.*entry 2.*outside 1..1"):
        read_devkit_mapping(mp, rp)
    mp.write_text("2011_09_26 only_two\n")
    with pytest.raises(FileFormatError, match=r"train_mapping.txt.*line 1"):
        read_devkit_mapping(mp, rp)


def test_plain_layout_image_sets(tmp_path):
    from ._fixtures import P_RECT_02, fmt, frame_image, write_png

    tr = tmp_path / "training"
    for i in range(3):
        write_png(tr / "image_2" / f"{i:06d}.png", frame_image(i))
        (tr / "calib").mkdir(parents=True, exist_ok=True)
        (tr / "calib" / f"{i:06d}.txt").write_text(
            f"P2: {fmt(P_RECT_02)}\nR0_rect: {fmt(np.eye(3))}\nTr_velo_to_cam: {fmt(np.eye(4)[:3])}\n")
    (tmp_path / "ImageSets").mkdir()
    (tmp_path / "ImageSets" / "val.txt").write_text("000001\n000002\n")
    objs = KittiObjectSet(tmp_path)
    assert objs.image_set("val") == [1, 2]
    assert image_tag(objs.frame(2).image) == 2 and np.allclose(objs.frame(2).p2_offset, P_RECT_02[:, 3])
    (tmp_path / "ImageSets" / "val.txt").write_text("000001\nabc\n")
    with pytest.raises(FileFormatError, match=r"val.txt.*line 2"):
        objs.image_set("val")
