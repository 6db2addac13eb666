"""The typed AP result: ap() against hand-derived values and the JSON, the JSON layout kept
exactly, reading it back, and bad names / bad files named in the error."""

from __future__ import annotations

import json

import numpy as np
import pytest

from plot_train.data.kitti.objects import KittiObject
from plot_train.eval.ap_result import APResult
from plot_train.eval.kitti_ap import DIFFICULTIES, KittiEvalConfig, evaluate_frames, evaluate_kitti
from plot_train.eval.labelset import LabelSet


def car(height: float, score: float | None = None) -> KittiObject:
    return KittiObject(type="Car", alpha=0.0, bbox=np.array([100.0, 100.0, 200.0, 100.0 + height]),
                       dims=np.array([1.5, 1.6, 4.0]), location=np.array([0.0, 1.5, 10.0]), ry=0.0, score=score)


def two_height_scene():
    """20 frames with a 100 px car and 21 with a 30 px car, each detected perfectly (own score).

    Easy (MIN_HEIGHT 40 px): the 30 px cars are ignored and so are their detections (too small,
    never false positives): n_gt = 20, every true positive a threshold, k = 20, precision 1 in
    slots 0..19: R40 = 19 / 40 = 47.5 %, R11 = slots 0, 4, ..., 16 = 5 / 11 = 45.4545 %.
    Moderate / Hard (MIN_HEIGHT 25 px): n_gt = 41, k = 41: R40 = R11 = 100 %.
    Every metric (2D, BEV, 3D, AOS with equal alphas) sees the same perfect matches.
    """
    gt, det = {}, {}
    for i in range(41):
        h = 100.0 if i < 20 else 30.0
        gt[f"{i:06d}"] = [car(h)]
        det[f"{i:06d}"] = [car(h, score=round(0.99 - 0.001 * i, 4))]
    return gt, det


R40_HAND = (47.5, 100.0, 100.0)
R11_HAND = (45.4545, 100.0, 100.0)


def test_ap_equals_hand_values_and_the_json():
    res = evaluate_frames(*two_height_scene(), classes=("Car", "Pedestrian"), iou_thresholds=(0.5, 0.3))
    js = res.to_json()
    ap = res.ap_result()
    for metric, key in (("2d", "bbox"), ("bev", "bev"), ("3d", "3d"), ("aos", "aos")):
        for iou, lab in ((0.5, "0.5"), (0.3, "0.3")):
            assert ap.ap("Car", metric, iou, "R40") == R40_HAND
            assert ap.ap("Car", metric, iou, "R11") == R11_HAND
            assert ap.ap("Car", metric, iou, "R40") == tuple(js["Car"][key]["R40"][lab])
            assert ap.ap("Pedestrian", metric, iou, "R40") == (0.0, 0.0, 0.0)  # no ground truth, no detection
    assert res.ap("Car", "3d", 0.3, "R40") == R40_HAND  # the evaluator's shortcut reads the same table
    assert ap.iou_thresholds("Car") == (0.5, 0.3) and ap.metrics == ("3d", "bev", "2d", "aos")


def _old_to_json(result, range_label=None) -> dict:
    """KittiEvalResult.to_json as it was before the typed result (revision 0f34a35), the reference
    that the JSON files (evaluate --json, standalone.json) must stay byte-identical to."""
    out: dict = {}
    metric_order = [m for m in ("3d", "bev", "bbox") if m in result.config.metrics]
    for cls in result.config.classes:
        entry: dict = {}
        for metric in metric_order:
            entry[metric] = {"R40": {}, "R11": {}}
        if "bbox" in result.config.metrics:
            entry["aos"] = {"R40": {}, "R11": {}}
        for metric in metric_order:
            for _, lab in result.config.thresholds_for(cls):
                cs = [result.curves[(cls, metric, lab, d, range_label)] for d in DIFFICULTIES]
                entry[metric]["R40"][lab] = [_r(c.ap_r40) for c in cs]
                entry[metric]["R11"][lab] = [_r(c.ap_r11) for c in cs]
                if metric == "bbox":
                    entry["aos"]["R40"][lab] = [_r(c.aos_r40) for c in cs]
                    entry["aos"]["R11"][lab] = [_r(c.aos_r11) for c in cs]
        out[cls] = entry
    return out


def _r(v):
    return None if v is None or not np.isfinite(v) else round(float(v), 4)


def _random_sets(seed: int):
    rng = np.random.default_rng(seed)
    gt, det = [], []
    for _ in range(12):
        g, d = [], []
        for _ in range(rng.integers(0, 4)):
            typ = str(rng.choice(["Car", "Pedestrian", "Van", "DontCare"]))
            x, z = rng.uniform(-8, 8), rng.uniform(5, 60)
            top = rng.uniform(100, 200)
            o = KittiObject(type=typ, occluded=int(rng.integers(0, 3)), alpha=float(rng.uniform(-3, 3)),
                            bbox=np.array([300.0, top, 380.0, top + rng.uniform(15, 90)]),
                            dims=np.array([1.5, 1.6, 4.0]), location=np.array([x, 1.6, z]), ry=float(rng.uniform(-3, 3)))
            g.append(o)
            if typ != "DontCare" and rng.random() < 0.8:
                d.append(KittiObject(type=typ, alpha=o.alpha + 0.1, bbox=o.bbox + rng.normal(0, 4, 4), dims=o.dims,
                                     location=o.location + rng.normal(0, 0.4, 3), ry=o.ry, score=float(rng.random())))
        gt.append(g)
        det.append(d)
    return LabelSet.from_objects(gt), LabelSet.from_objects(det)


@pytest.mark.parametrize("config", [
    KittiEvalConfig(),
    KittiEvalConfig(classes=("Car",), iou_thresholds=(0.7, 0.5), iou_labels=("0.70", "0.5"), ranges=((0.0, 30.0),)),
    KittiEvalConfig(classes=("Pedestrian", "Car"), iou_thresholds=(0.3,), metrics=("bev", "3d")),
    KittiEvalConfig(classes=("Car", "Pedestrian"), iou_thresholds=(0.5,), metrics=("bbox",),
                    class_iou={"Car": ((0.7, "0.7"), (0.5, "0.5"))}),
    KittiEvalConfig(classes=("Car",), iou_thresholds=()),
])
def test_json_is_byte_identical_to_the_old_layout_and_reads_back(config):
    gt, det = _random_sets(3)
    res = evaluate_kitti(gt, det, config)
    for rlab in [None] + ["0-30"] * bool(config.ranges):
        text = json.dumps(res.to_json(rlab), indent=2)
        assert text == json.dumps(_old_to_json(res, rlab), indent=2)
        back = APResult.from_json(json.loads(text), "run/ap.json")
        assert back == res.ap_result(rlab)
        assert json.dumps(back.to_json(), indent=2) == text


def test_labels_given_by_the_user_are_kept_and_found_by_number():
    res = evaluate_frames(*two_height_scene(), classes=("Car",), iou_thresholds=(0.5,))
    cfg = KittiEvalConfig(classes=("Car",), iou_thresholds=(0.5,), iou_labels=("0.50",))
    gt, det = two_height_scene()
    ids = sorted(gt)
    labelled = evaluate_kitti(LabelSet.from_objects([gt[i] for i in ids]), LabelSet.from_objects([det[i] for i in ids]),
                              cfg)
    assert list(labelled.to_json()["Car"]["3d"]["R40"]) == ["0.50"]
    assert labelled.ap("Car", "3d", 0.5, "R40") == res.ap("Car", "3d", 0.5, "R40") == R40_HAND
    assert APResult.from_json(labelled.to_json()).iou_label("Car", 0.5) == "0.50"


def test_bad_names_raise_naming_the_valid_ones():
    gt, det = _random_sets(1)
    ap = evaluate_kitti(gt, det, KittiEvalConfig(classes=("Car",), iou_thresholds=(0.5,),
                                                 metrics=("bev", "3d"))).ap_result()
    with pytest.raises(ValueError, match=r"class 'Truck' was not evaluated; classes: \('Car',\)"):
        ap.ap("Truck", "3d", 0.5, "R40")
    with pytest.raises(ValueError, match=r"unknown metric 'bbox'; valid: \('3d', 'bev', '2d', 'aos'\)"):
        ap.ap("Car", "bbox", 0.5, "R40")
    with pytest.raises(ValueError, match=r"metric '2d' was not evaluated; metrics: \('3d', 'bev'\)"):
        ap.ap("Car", "2d", 0.5, "R40")
    with pytest.raises(ValueError, match=r"unknown recall sampling 'R41'; valid: \('R40', 'R11'\)"):
        ap.ap("Car", "3d", 0.5, "R41")
    with pytest.raises(ValueError, match=r"IoU 0.7 was not evaluated for 'Car'; thresholds: \(0.5,\)"):
        ap.ap("Car", "3d", 0.7, "R40")
    with pytest.raises(TypeError, match="iou must be a number"):
        ap.ap("Car", "3d", "0.5", "R40")


def test_bad_json_names_the_source_and_the_field():
    good = {"Car": {"3d": {"R40": {"0.5": [1.0, 2.0, 3.0]}, "R11": {"0.5": [1.0, 2.0, None]}}}}
    assert APResult.from_json(good).ap("Car", "3d", 0.5, "R11") == (1.0, 2.0, None)
    cases = [
        ({"Car": {"3d": {"R40": {"0.5": [1.0, 2.0, 3.0]}}}}, r"ap\.json: \['Car'\]\['3d'\] must hold exactly"),
        ({"Car": {"3d": {"R40": {"0.5": [1, 2]}, "R11": {"0.5": [1, 2, 3]}}}},
         r"ap\.json: \['Car'\]\['3d'\]\['R40'\]\['0\.5'\] must be \[easy, moderate, hard\]"),
        ({"Car": {"3d": {"R40": {"0.5": [1, "x", 3]}, "R11": {"0.5": [1, 2, 3]}}}}, r"must hold numbers or null"),
        ({"Car": {"3d": {"R40": {"loose": [1, 2, 3]}, "R11": {"loose": [1, 2, 3]}}}},
         r"ap\.json: \['Car'\]: IoU label 'loose' is not a number"),
        ({"Car": {"2d": {}}}, r"unknown metrics \['2d'\]; valid: \('3d', 'bev', 'bbox', 'aos'\)"),
        ({"Car": {"3d": {"R40": {"0.5": [1, 2, 3]}, "R11": {"0.3": [1, 2, 3]}}}}, r"R40 has IoU labels"),
        ([1, 2], r"ap\.json: expected an object"),
    ]
    for data, message in cases:
        with pytest.raises(ValueError, match=message):
            APResult.from_json(data, "ap.json")
