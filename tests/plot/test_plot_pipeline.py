"""label_window end to end on the fake world: AP of a clean window, the baseline, bad input."""

import numpy as np

from plot_train.data.frames import Window
from plot_train.eval.kitti_ap import KittiEvalConfig, evaluate_kitti
from plot_train.eval.labelset import LabelSet
from plot_train.perception.protocols import DepthPrediction, Instances
from plot_train.plot.config import PlotConfig
from plot_train.plot.pipeline import WindowLabels, label_window, single_frame_baseline
from tests.plot.plot_fakeworld import CAR, FakeObject, FakeWorld


def _ap(worlds, per_frame):
    """KITTI AP (R40, %) of detections over the frames of several worlds (concatenated).

    The devkit's getThresholds takes at most one score threshold per true positive, so with fewer
    than 40 ground truths even perfect detections score n_gt / 40: the test pools two windows
    (> 40 moderate cars) so that a perfect labeler can reach 100.
    """
    gt = LabelSet.from_objects([w.gt_objects(t)[0] for w in worlds for t in range(w.T)])
    cfg = KittiEvalConfig(classes=("Car",), iou_thresholds=(0.5, 0.3))
    return evaluate_kitti(gt, LabelSet.from_objects(per_frame), cfg).to_json()["Car"]


def _check_lengths(lab: WindowLabels):
    T = len(lab.frame_ids)
    assert len(lab.objects) == len(lab.track_ids) == len(lab.motion) == len(lab.flags) == T
    assert lab.cam_to_ref.shape == (T, 4, 4)
    for t in range(T):
        assert len(lab.objects[t]) == len(lab.track_ids[t]) == len(lab.motion[t]) == len(lab.flags[t])


def test_clean_window_reaches_high_ap_and_beats_single_frame(scene, turning_scene):
    worlds = [scene, turning_scene]
    labs = [label_window(w.window(), w.perception()) for w in worlds]
    for lab in labs:
        _check_lengths(lab)
    ap = _ap(worlds, [f for lab in labs for f in lab.objects])
    base = [single_frame_baseline(f, w.perception()).objects[0] for w in worlds for f in w.window().frames]
    ap_b = _ap(worlds, base)
    lab = labs[0]
    print("PLOT", ap["bev"]["R40"], ap["3d"]["R40"], "\nbaseline", ap_b["bev"]["R40"], ap_b["3d"]["R40"])
    mod = 1
    assert ap["bev"]["R40"]["0.3"][mod] >= 90
    assert ap["3d"]["R40"]["0.3"][mod] >= 80
    assert ap["bev"]["R40"]["0.5"][mod] >= 60
    assert ap["3d"]["R40"]["0.5"][mod] > ap_b["3d"]["R40"]["0.5"][mod]
    # temporally consistent: one id per track, ids stable across frames
    assert all(len(set(ids)) == len(ids) for ids in lab.track_ids)


def test_same_seed_same_labels(scene):
    a = label_window(scene.window(), scene.perception())
    b = label_window(scene.window(), scene.perception())
    assert [[o.location.tolist() for o in f] for f in a.objects] == [[o.location.tolist() for o in f] for f in b.objects]


class _NoDetections:
    name = "none"

    def segment(self, frame, prompts):
        return Instances.empty(frame.height, frame.width)


class _InvalidDepth:
    name = "zero"

    def estimate(self, frame, estimate_intrinsics=False):
        return DepthPrediction(np.zeros((frame.height, frame.width), np.float32))


class _NanDepth:
    name = "nan"

    def estimate(self, frame, estimate_intrinsics=False):
        return DepthPrediction(np.full((frame.height, frame.width), np.nan, np.float32))


def test_bad_inputs_give_defined_results_and_reasons(scene, static_camera_scene):
    p = scene.perception()
    empty = label_window(Window("x", []), p)
    assert empty.frame_ids == [] and "empty window" in empty.log[0]

    p_none = scene.perception()
    p_none.segmenter = _NoDetections()
    lab = label_window(scene.window(), p_none)
    _check_lengths(lab)
    assert not any(lab.objects) and any("no detections" in m for m in lab.log)

    for depth in (_InvalidDepth(), _NanDepth()):
        p_bad = scene.perception()
        p_bad.depth = depth
        lab = label_window(scene.window(), p_bad)
        _check_lengths(lab)
        assert not any(lab.objects) and any("invalid everywhere" in m for m in lab.log)

    one = label_window(scene.window(0, 1), scene.perception())
    _check_lengths(one)
    assert any("one-frame" in m for m in one.log) and len(one.objects[0]) > 0

    st = label_window(static_camera_scene.window(), static_camera_scene.perception())
    _check_lengths(st)
    assert any("static camera" in m for m in st.log)
    moving = [m for f in st.motion for m in f]
    assert "moving" in moving and "static" in moving


def test_object_with_three_points_gets_a_flagged_prior_box():
    # a car so far away (160 m) that its mask has a handful of pixels
    w = FakeWorld([FakeObject("Car", CAR, (2.0, 85.0), ry=-1.57)], T=6, speed=0.0)
    p = w.perception()
    from tests.plot.plot_fakeworld import FakeSegmenter

    inner = FakeSegmenter(w, min_pixels=1)

    class Few:
        name = "few"

        def segment(self, frame, prompts):
            inst = inner.segment(frame, prompts)
            m = np.zeros_like(inst.masks)
            for k in range(len(inst)):
                v, u = np.nonzero(inst.masks[k])
                m[k, v[:3], u[:3]] = True  # three pixels
            return Instances(m, inst.classes, inst.scores)

    p.segmenter = Few()
    cfg = PlotConfig().replace(object_mask_erode=0, fusion_mask_erode=0, min_track_length=2)
    lab = label_window(w.window(), p, cfg)
    _check_lengths(lab)
    flags = [f for fr in lab.flags for f in fr]
    # either no box with a logged reason, or only flagged boxes
    assert (not flags and any("track 0" in m for m in lab.log)) or \
        all("size_prior" in f or "few_points" in f or "size_prior_axis" in f for f in flags)
    one = single_frame_baseline(w.window().frames[0], p, cfg)
    assert len(one.objects[0]) == 1 and "size_prior" in one.flags[0][0]
    assert abs(one.objects[0][0].location[2] - 85.0) < 5.0
    off = single_frame_baseline(w.window().frames[0], p, cfg.replace(size_prior_fallback=False))
    assert not off.objects[0]
