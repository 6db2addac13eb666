"""label_2 files: real samples, KITTI conventions on real boxes, round trip, errors."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.data.kitti.calib import read_calib_file
from plot_train.data.kitti.labels import (
    DECIMALS,
    KittiFormatError,
    box7_to_objects,
    objects_to_box7,
    read_label_file,
    write_label_file,
)
from plot_train.data.kitti.objects import KITTI_CLASSES, KittiObject
from plot_train.geometry.boxes import box2d_from_corners, box7_corners, ry_to_alpha
from plot_train.geometry.rotations import wrap_angle


def test_real_label_file(object_tiny_root):
    objs = read_label_file(object_tiny_root / "label_2" / "000000.txt")
    # "Pedestrian 0.00 0 -0.20 712.40 143.00 810.73 307.92 1.89 0.48 1.20 1.84 1.47 8.41 0.01"
    assert len(objs) == 1
    o = objs[0]
    assert o.type == "Pedestrian" and o.truncated == 0.0 and o.occluded == 0 and o.alpha == -0.20
    assert np.allclose(o.bbox, [712.40, 143.00, 810.73, 307.92])
    assert np.allclose(o.dims, [1.89, 0.48, 1.20]) and np.allclose(o.location, [1.84, 1.47, 8.41])
    assert o.ry == 0.01 and o.score is None
    assert np.allclose(objects_to_box7(objs), [[1.84, 1.47, 8.41, 1.89, 0.48, 1.20, 0.01]])


def _real_objects(root):
    pairs = []
    for path in sorted((root / "label_2").glob("*.txt")):
        calib = read_calib_file(root / "calib" / path.name)
        pairs += [(o, calib) for o in read_label_file(path) if o.type != "DontCare"]
    return pairs


def test_convention_alpha_matches_real_labels(object_tiny_root):
    # KITTI's own labels obey alpha = ry - atan2(x, z) to their 0.01 printing (median 0.005
    # rad on these 95 objects); a few cars 3-6 m away are off by up to 0.05 rad in the
    # dataset itself. The opposite sign, ry + atan2(x, z), is off by 0.37 rad (median).
    objs = [o for o, _ in _real_objects(object_tiny_root)]
    errs = [abs(wrap_angle(ry_to_alpha(o.ry, o.location[0], o.location[2]) - o.alpha)) for o in objs]
    wrong = [abs(wrap_angle(o.ry + np.arctan2(o.location[0], o.location[2]) - o.alpha)) for o in objs]
    assert len(errs) > 50 and np.median(errs) < 0.01 and max(errs) < 0.06
    assert np.median(wrong) > 0.2


def test_convention_real_3d_boxes_project_onto_annotated_2d_boxes(object_tiny_root):
    # Corner order, dims order (h, w, l), bottom-centre location and the R_y sign together:
    # projecting KITTI's 3D boxes through P2 must land on its hand-drawn 2D boxes.
    ious, vertical = [], []
    for o, calib in _real_objects(object_tiny_root):
        if o.truncated > 0.05 or o.occluded > 0 or o.type not in ("Car", "Van", "Pedestrian"):
            continue
        corners = box7_corners(objects_to_box7([o])) + calib.p2_offset
        box = box2d_from_corners(corners, calib.K, 1242, 375)[0]
        vertical.append(np.abs(box[[1, 3]] - o.bbox[[1, 3]]).max())
        if o.type != "Pedestrian":  # a walker's 3D box is wider than its 2D silhouette
            inter = np.maximum(0, np.minimum(box[2:], o.bbox[2:]) - np.maximum(box[:2], o.bbox[:2])).prod()
            union = np.prod(box[2:] - box[:2]) + np.prod(o.bbox[2:] - o.bbox[:2]) - inter
            ious.append(inter / union)
    assert len(ious) >= 10 and len(vertical) >= 15
    # Measured on these 30 frames: car IoU median 0.97; top/bottom within ~1 px.
    assert np.median(ious) > 0.9 and min(ious) > 0.75
    assert np.median(vertical) < 1.5 and max(vertical) < 4.0


def test_convention_wrong_yaw_sign_would_be_caught(object_tiny_root):
    # The same check with ry negated must be clearly worse (guards the test above).
    good, bad = [], []
    for o, calib in _real_objects(object_tiny_root):
        if o.truncated > 0.05 or o.occluded > 0 or o.type != "Car" or abs(np.sin(2 * o.ry)) < 0.3:
            continue
        for sign, out in ((1, good), (-1, bad)):
            b = objects_to_box7([o])
            b[0, 6] *= sign
            box = box2d_from_corners(box7_corners(b) + calib.p2_offset, calib.K, 1242, 375)[0]
            out.append(np.abs(box - o.bbox).mean())
    assert good and np.median(bad) > 2 * np.median(good)


finite = dict(allow_nan=False, allow_infinity=False)
objects = st.builds(
    KittiObject,
    type=st.sampled_from(KITTI_CLASSES),
    truncated=st.floats(0, 1, **finite),
    occluded=st.integers(-1, 3),
    alpha=st.floats(-np.pi, np.pi, **finite),
    bbox=st.lists(st.floats(-10, 1300, **finite), min_size=4, max_size=4),
    dims=st.lists(st.floats(-1, 20, **finite), min_size=3, max_size=3),
    location=st.lists(st.floats(-1000, 100, **finite), min_size=3, max_size=3),
    ry=st.floats(-np.pi, np.pi, **finite),
    score=st.one_of(st.none(), st.floats(0, 1, **finite)),
)


@settings(max_examples=40, deadline=None)
@given(st.lists(objects, max_size=6))
def test_label_roundtrip(tmp_path_factory, objs):
    path = tmp_path_factory.mktemp("labels") / "label_2" / "000012.txt"
    write_label_file(path, objs)
    back = read_label_file(path)
    assert len(back) == len(objs)
    tol = {k: 0.5 * 10.0 ** -d + 1e-9 for k, d in DECIMALS.items()}
    for a, b in zip(objs, back):
        assert a.type == b.type and a.occluded == b.occluded
        assert abs(a.truncated - b.truncated) <= tol["truncated"]
        assert abs(a.alpha - b.alpha) <= tol["alpha"] and abs(a.ry - b.ry) <= tol["ry"]
        assert np.all(np.abs(a.bbox - b.bbox) <= tol["bbox"])
        assert np.all(np.abs(a.dims - b.dims) <= tol["dims"])
        assert np.all(np.abs(a.location - b.location) <= tol["location"])
        assert (a.score is None) == (b.score is None)
        if a.score is not None:
            assert abs(a.score - b.score) <= tol["score"]


def test_written_lines_look_like_kitti(tmp_path):
    o = KittiObject("Car", 0.0, 1, -1.5712, [100, 120.5, 200, 180], [1.5, 1.6, 3.9], [1.0, 1.7, 20.0], -1.6, 0.87654)
    write_label_file(tmp_path / "a.txt", [o])
    line = (tmp_path / "a.txt").read_text()
    assert line == "Car 0.00 1 -1.5712 100.00 120.50 200.00 180.00 1.50 1.60 3.90 1.00 1.70 20.00 -1.6000 0.8765\n"
    assert len(line.split()) == 16
    write_label_file(tmp_path / "b.txt", [])
    assert (tmp_path / "b.txt").read_text() == "" and read_label_file(tmp_path / "b.txt") == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]  # no temp files


def _label(tmp_path, text):
    path = tmp_path / "label_2" / "000012.txt"
    path.parent.mkdir(exist_ok=True)
    path.write_text(text)
    return path


GOOD = "Car 0.00 0 -1.58 587.01 173.33 614.12 200.12 1.65 1.67 3.64 -0.65 1.71 46.70 -1.59\n"


@pytest.mark.parametrize("bad_line,message", [
    (GOOD.replace("-1.59", "abc"), r"label_2/000012.txt line 3: field 'ry' = 'abc' is not a number"),
    (GOOD.replace(" 0 -1.58", " x -1.58"), r"line 3: field 'occluded' = 'x' is not a number"),
    (GOOD.replace(" 0 -1.58", " 1.5 -1.58"), r"line 3: field 'occluded' = '1.5' is not an integer"),
    (GOOD.replace("46.70", "nan"), r"line 3: field 'z' = 'nan' is not finite"),
    (GOOD.replace(" -1.59", ""), r"line 3: expected 15 or 16 fields .* got 14"),
    (GOOD.replace("-1.59", "-1.59 0.5 7"), r"line 3: expected 15 or 16 fields .* got 17"),
    (GOOD.replace("-1.59", "-1.59 high"), r"line 3: field 'score' = 'high' is not a number"),
])
def test_bad_label_errors_name_file_line_field(tmp_path, bad_line, message):
    path = _label(tmp_path, GOOD + "\n" + bad_line)  # line 2 is blank, line 3 is bad
    with pytest.raises(KittiFormatError, match=message):
        read_label_file(path)


def test_write_refuses_bad_objects(tmp_path):
    bad = KittiObject("Car", location=[1.0, np.nan, 3.0])
    with pytest.raises(ValueError, match=r"object 1 \(Car\): field 'y' = nan is not finite"):
        write_label_file(tmp_path / "x.txt", [KittiObject("Car"), bad])
    with pytest.raises(ValueError, match="field 'type'"):
        write_label_file(tmp_path / "x.txt", [KittiObject("Big car")])
    assert not (tmp_path / "x.txt").exists()


def test_box7_to_objects_roundtrip():
    K = np.array([[707.0493, 0.0, 604.0814], [0.0, 707.0493, 180.5066], [0.0, 0.0, 1.0]])
    b = np.array([[2.0, 1.6, 15.0, 1.5, 1.7, 4.0, 0.3], [-4.0, 1.7, 30.0, 1.8, 0.6, 0.9, -2.0]])
    objs = box7_to_objects(b, ["Car", "Pedestrian"], K, 1242, 375, scores=np.array([0.9, 0.4]))
    assert np.allclose(objects_to_box7(objs), b)
    assert np.isclose(objs[0].alpha, ry_to_alpha(0.3, 2.0, 15.0)) and objs[1].score == 0.4
    assert np.allclose(objs[0].bbox, box2d_from_corners(box7_corners(b[:1]), K, 1242, 375)[0])
    assert np.array_equal(box7_to_objects(b, ["Car", "Car"])[0].bbox, np.zeros(4))
    assert objects_to_box7([]).shape == (0, 7)
