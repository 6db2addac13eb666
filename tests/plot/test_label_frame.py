"""Labels in KITTI's frame (issue 14, item 1): PLOT reasons in camera 2's own frame (K alone) and
writes ``label_2`` in rectified camera 0's, location - t with t = K^-1 P2[:, 3] (``Frame.rect_to_cam_offset``);
readers that go back into PLOT's frame add t again.

What is checked, against geometry derived here:
- a label written by both stores, projected with the full P2 = K [I | t] (what the trainer and every
  KITTI tool do), lands on PLOT's own 2D box (the projection of its box with K in camera 2). In
  memory the match is exact (1e-6 px); through a label file the printed 0.01 m of the location moves
  a corner by at most f * 0.005 m * (1 + |x| / z) / z: under 0.6 px for the boxes here (z >= 10 m),
  so ``PIXEL_TOL`` = 1 px, while the old behaviour (location written unchanged) misses by
  f * 0.06 / z > 2 px (boxes at 10-18 m), which the test also asserts;
- write -> read -> back into PLOT's frame gives PLOT's objects again: exactly in memory (1e-12), to
  half a printed unit through the file;
- a zero offset (synthetic worlds, plain video) changes nothing, bit for bit;
- on the real clip's calibration (``../shared/data``, skipped when absent) the same, with t_2 =
  (0.0598, -0.0004, 0.0027) m.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.data.frames import Frame, Window
from plot_train.data.kitti.labels import (
    DECIMALS,
    format_label_line,
    from_label_frame,
    parse_label_line,
    to_label_frame,
)
from plot_train.geometry.boxes import box2d_from_corners, box7_corners
from plot_train.plot.boxes import FrameBox, to_kitti
from plot_train.plot.label_store import KittiFolderStore, LabelCacheStore
from plot_train.plot.pipeline import WindowLabels
from plot_train.plot.sequence import LabeledWindow
from plot_train.plot.windows import SyntheticSpan, WindowTask
from tests.realclip._helpers import shared_data

W, H = 1242, 375
# KITTI's P_rect_02 of 2011_09_26 (the real clip's): K and P[:, 3] (pixels * metres)
K_KITTI = np.array([[721.5377, 0.0, 609.5593], [0.0, 721.5377, 172.854], [0.0, 0.0, 1.0]])
P4_KITTI = np.array([44.85728, 0.2163791, 0.002745884])
PIXEL_TOL = 1.0
OLD_MISS_PX = 2.0
# boxes in PLOT's frame (camera 2's own): bottom centre (x, y, z), (h, w, l), ry
BOXES = [((-3.2, 1.7, 12.0), (1.5, 1.7, 4.2), 0.3), ((2.5, 1.6, 18.0), (1.6, 1.8, 4.6), -1.4),
         ((0.4, 1.65, 10.0), (1.5, 1.6, 3.9), 1.57)]


def _plot_objects(K: np.ndarray) -> list:
    """PLOT's labels of BOXES: to_kitti, the 2D box projected with K in camera 2's own frame."""
    objs = [to_kitti(FrameBox(np.array(loc), np.array(dims), ry, []), "Car", 0.9, K, W, H) for loc, dims, ry in BOXES]
    assert all(o is not None for o in objs)
    return objs


def _project_full_p2(objs: list, P: np.ndarray) -> np.ndarray:
    """(N, 4) 2D boxes of label_2 objects projected with the full P (3, 4), as a KITTI reader does."""
    b7 = np.array([[*o.location, *o.dims, o.ry] for o in objs])
    corners = box7_corners(b7)
    # K [I | t] X = K (X + t): project the corners moved by t with K
    t = np.linalg.solve(P[:, :3], P[:, 3])
    return box2d_from_corners(corners + t, P[:, :3], W, H)


def _window(K: np.ndarray, p2_offset: np.ndarray, objs: list) -> tuple[WindowTask, LabeledWindow]:
    """A one-frame sequence window whose frame has the calibration (K, P2[:, 3]) and PLOT's ``objs``."""
    task = WindowTask("0000_000005", "sequence", "0000", ("000005",), "sequences/0000/label_2",
                      SyntheticSpan("/nowhere", "0000", 5, 6), seq_index=0)
    frame = Frame(np.zeros((H, W, 3), np.uint8), K, ("0000", 5), p2_offset=p2_offset)
    labels = WindowLabels.empty("0000", [5], "window 0000:5-5 (1 frame)")
    labels.objects[0] = objs
    labels.track_ids[0] = list(range(len(objs)))
    labels.motion[0] = ["static"] * len(objs)
    labels.flags[0] = [[] for _ in objs]
    return task, LabeledWindow(Window("0000", [frame]), labels)


def _check_written(tmp_path, K: np.ndarray, p4: np.ndarray) -> None:
    """Both stores write label_2 lines that the full P2 projects onto PLOT's 2D boxes."""
    P = np.c_[K, p4]
    t = np.linalg.solve(K, p4)
    plot = _plot_objects(K)
    task, labeled = _window(K, p4, plot)
    np.testing.assert_allclose(labeled.window.frames[0].rect_to_cam_offset, t, atol=1e-15)
    # in memory: exact
    exact = to_label_frame(plot, t)
    np.testing.assert_allclose(_project_full_p2(exact, P), [o.bbox for o in plot], atol=1e-6)
    # the old frame (PLOT's location written unchanged) is off by f * 0.06 / z px, counted by the full P2
    old = _project_full_p2(plot, P)
    assert np.abs(old - np.array([o.bbox for o in plot]))[:, [0, 2]].max(1).min() > OLD_MISS_PX
    for store in (KittiFolderStore(tmp_path / "out"), LabelCacheStore(tmp_path / "cache", {}, {})):
        store.write_window(task, labeled)
        written = store.read_frame(task, 5)
        for w, e, p in zip(written, exact, plot):
            np.testing.assert_allclose(w.location, e.location, atol=0.5 * 10 ** -DECIMALS["location"] + 1e-9)
            np.testing.assert_allclose(w.bbox, p.bbox, atol=0.5 * 10 ** -DECIMALS["bbox"] + 1e-9)  # image: unchanged
            assert w.ry == pytest.approx(p.ry, abs=0.5e-4 + 1e-9)
            # alpha is re-taken from the written location: ry - atan2(x, z) still holds on the line (to the
            # printed 0.005 m of x and z: 0.005 * 2 / z rad)
            gap = w.alpha - (p.ry - np.arctan2(w.location[0], w.location[2]))
            assert abs(np.angle(np.exp(1j * gap))) < 1e-3
        np.testing.assert_allclose(_project_full_p2(written, P), [o.bbox for o in plot], atol=PIXEL_TOL)
        # read back into PLOT's frame: PLOT's objects, to half a printed unit
        back = from_label_frame(written, labeled.window.frames[0].rect_to_cam_offset)
        for b, p in zip(back, plot):
            np.testing.assert_allclose(b.location, p.location, atol=0.5 * 10 ** -DECIMALS["location"] + 1e-9)
            assert b.alpha == pytest.approx(p.alpha, abs=0.5e-4 + 1e-6)


def test_synthetic_offset_labels_project_onto_plots_boxes(tmp_path):
    """A made-up camera with a KITTI-sized offset t = (0.06, -0.001, 0.003) m and another K: runs without ../shared."""
    K = np.array([[700.0, 0.0, 620.0], [0.0, 700.0, 180.0], [0.0, 0.0, 1.0]])
    _check_written(tmp_path, K, K @ np.array([0.06, -0.001, 0.003]))


@pytest.mark.realdata
def test_real_calibration_labels_project_onto_plots_boxes(tmp_path):
    """The real clip's calibration read by the KITTI raw loader: t_2 as derived in
    tests/realclip/test_real_labels_bench.py, and the written labels on PLOT's 2D boxes."""
    from plot_train.data.loaders.kitti_raw import load_kitti_raw_drive

    drive = shared_data() / "kitti_raw_clip" / "2011_09_26" / "clip_sync"
    if not drive.is_dir():
        pytest.skip(f"real KITTI sample {drive} not present (set PLOT_TRAIN_SHARED_DATA)")
    seq = load_kitti_raw_drive(drive)
    frame = seq.frames([0])[0]
    np.testing.assert_allclose(frame.K, K_KITTI, atol=1e-9)
    np.testing.assert_allclose(frame.p2_offset, P4_KITTI, atol=1e-9)
    assert frame.rect_to_cam_offset == pytest.approx([0.059849, -0.000358, 0.002746], abs=2e-6)
    _check_written(tmp_path, np.asarray(frame.K), np.asarray(frame.p2_offset))


def test_zero_offset_changes_nothing_bit_for_bit():
    """Synthetic worlds have P2[:, 3] = 0: the written lines are PLOT's, byte for byte."""
    plot = _plot_objects(K_KITTI)
    for moved in (to_label_frame(plot, np.zeros(3)), from_label_frame(plot, np.zeros(3))):
        assert [format_label_line(o) for o in moved] == [format_label_line(o) for o in plot]
        for m, p in zip(moved, plot):
            assert m is not p and m.alpha == p.alpha and (m.location == p.location).all()
    assert (Frame(np.zeros((2, 2, 3), np.uint8), K_KITTI, ("s", 0)).rect_to_cam_offset == 0).all()


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-20, 20), y=st.floats(-2, 3), z=st.floats(2, 80), ry=st.floats(-3.14, 3.14),
       t=st.tuples(st.floats(-0.6, 0.6), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05)))
def test_round_trip_into_plots_frame_is_exact(x, y, z, ry, t):
    """to_label_frame then from_label_frame returns PLOT's object (1e-12), and the label keeps
    alpha = ry - atan2(x, z) on its own location when PLOT's did."""
    from plot_train.data.kitti.objects import KittiObject
    from plot_train.geometry.boxes import ry_to_alpha

    o = KittiObject("Car", 0.1, 0, float(ry_to_alpha(ry, x, z)), np.array([1.0, 2.0, 3.0, 4.0]),
                    np.array([1.5, 1.6, 3.9]), np.array([x, y, z]), ry, 0.5)
    lab = to_label_frame([o], np.array(t))[0]
    np.testing.assert_allclose(lab.location, o.location - np.array(t), atol=1e-12)
    assert abs(np.angle(np.exp(1j * (lab.alpha - float(ry_to_alpha(ry, *lab.location[[0, 2]])))))) < 1e-9
    back = from_label_frame([lab], np.array(t))[0]
    np.testing.assert_allclose(back.location, o.location, atol=1e-12)
    assert abs(np.angle(np.exp(1j * (back.alpha - o.alpha)))) < 1e-12
    assert (back.bbox == o.bbox).all() and (back.dims == o.dims).all() and back.ry == o.ry
    assert parse_label_line(format_label_line(lab)).type == "Car"


def test_selftrain_merge_maps_label_frame_predictions_with_the_image_cameras_poses():
    """Predictions are in label_2's frame, cam_to_ref poses the image's camera. Keyframe B's camera is
    A's turned 90 deg about y and moved 3 m: one physical point P (A's camera: (2, 1.5, 15)) predicted in
    both frames maps to the same reference point once each is moved by t before its pose
    (agree_distance 1 cm); without the offsets the two differ by |(R_B - I) t| = 0.06 * sqrt(2) m and the
    prediction is not confirmed."""
    from plot_train.data.kitti.objects import KittiObject
    from plot_train.geometry.rotations import yaw_to_matrix
    from plot_train.train.selftrain import MergeRule, MergeStats, merge_window

    t = np.array([0.06, 0.0, 0.0])
    T_b = np.eye(4)
    T_b[:3, :3] = yaw_to_matrix(np.array([np.pi / 2]))[0]
    T_b[:3, 3] = [0.0, 0.0, 3.0]
    p_a = np.array([2.0, 1.5, 15.0])
    p_b = np.linalg.solve(T_b[:3, :3], p_a - T_b[:3, 3])

    def pred(p_cam):
        return KittiObject("Car", bbox=np.array([1.0, 2.0, 3.0, 4.0]), dims=np.array([1.5, 1.6, 3.9]),
                           location=p_cam - t, ry=0.0, score=0.9)

    frames = {"a": ([], [], [pred(p_a)], np.eye(4)), "b": ([], [], [pred(p_b)], T_b)}
    rule = MergeRule(agree_distance=0.01)
    with_t, without = MergeStats(), MergeStats()
    merged = merge_window(frames, rule, with_t, {"a": t, "b": t})
    assert with_t.added == 2 and [len(v) for v in merged.values()] == [1, 1]
    merge_window(frames, rule, without)
    assert without.added == 0 and without.rejected_unconfirmed == 2
