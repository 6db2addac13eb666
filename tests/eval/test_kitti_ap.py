"""KITTI AP: hand-computable scenes, and random sets against a slow transcription of the devkit.

The scenes use one Car per frame, 2D box 100 px tall (valid for Easy), a perfect detection with a
distinct score (so that each true positive is its own score threshold). With n_gt ground truths
all found and no false positive, precision is 1 at every sampled threshold, and the devkit's
``getThresholds`` keeps min(n_gt, 41) thresholds when n_gt <= 41: precision[i] = 1 for i < k,
0 after. So R40 = (k - 1) / 40 (slot 0 is not counted) and R11 = ceil(k / 4) / 11.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from plot_train.data.kitti.objects import KittiObject
from plot_train.eval.kitti_ap import KittiEvalConfig, evaluate_kitti, get_thresholds
from plot_train.eval.labelset import LabelSet
from plot_train.geometry.iou import iou_2d
from tests.eval._ref_geometry import ref_bev_inter


def car(x=0.0, z=10.0, typ="Car", occ=0, trunc=0.0, bbox=(100, 100, 200, 200), score=None, alpha=0.0,
        dims=(1.5, 1.6, 4.0), ry=0.0):
    return KittiObject(type=typ, truncated=trunc, occluded=occ, alpha=alpha, bbox=np.array(bbox, float),
                       dims=np.array(dims), location=np.array([x, 1.5, z]), ry=ry, score=score)


def perfect_scene(n: int):
    """n frames, one Car each, detected perfectly with scores 0.99, 0.98, ..."""
    gt = [[car()] for _ in range(n)]
    det = [[car(score=round(0.99 - 0.001 * i, 4))] for i in range(n)]
    return gt, det


def run(gt, det, ious=(0.5,), classes=("Car",)):
    res = evaluate_kitti(LabelSet.from_objects(gt), LabelSet.from_objects(det),
                         KittiEvalConfig(classes=classes, iou_thresholds=ious))
    return res.to_json()


def test_one_perfect_detection_few_gt_effect():
    # n_gt = 1: one threshold, precision = [1, 0, ..., 0] -> R40 = 0 / 40 = 0, R11 = 1 / 11 = 9.0909.
    j = run(*perfect_scene(1))
    for metric in ("3d", "bev", "bbox", "aos"):
        assert j["Car"][metric]["R40"]["0.5"] == [0.0, 0.0, 0.0]
        assert j["Car"][metric]["R11"]["0.5"] == pytest.approx([100 / 11] * 3, abs=1e-4)


@pytest.mark.parametrize("n, r40, r11", [
    (20, 19 / 40, 5 / 11),  # k = 20: slots 1..19 of 40; slots 0,4,...,16 of 11
    (40, 39 / 40, 10 / 11),  # k = 40: slot 40 is empty
    (41, 1.0, 1.0),  # k = 41: full curve
])
def test_41_threshold_sampling_with_few_gt(n, r40, r11):
    j = run(*perfect_scene(n))
    assert j["Car"]["3d"]["R40"]["0.5"] == pytest.approx([100 * r40] * 3, abs=1e-4)
    assert j["Car"]["3d"]["R11"]["0.5"] == pytest.approx([100 * r11] * 3, abs=1e-4)


def test_get_thresholds_skips_scores_when_gt_outnumber_recall_steps():
    # 41 true positives of 42 ground truths, all kept so far: score i is skipped when
    # (i+2)/42 - i/40 < i/40 - (i+1)/42, i.e. 40 (2i + 3) < 84 i, i > 30. At i = 30 both sides are
    # equal in exact arithmetic; the devkit's running recall (0.025 added 30 times in double) is
    # 0.7500000000000002, which tips the tie: i = 30 is skipped. Afterwards the recall step lags
    # behind and every score is kept, so 40 thresholds remain.
    acc = 0.0
    for _ in range(30):
        acc += 1 / 40.0
    assert acc > 0.75
    scores = np.linspace(0.9, 0.5, 41)
    t = get_thresholds(scores, 42)
    assert t.size == 40
    assert scores[30] not in t and scores[29] in t and scores[31] in t


def test_false_positive_inside_dontcare_only_forgiven_in_2d():
    gt, det = perfect_scene(41)
    # A top-scored false positive whose 2D box lies inside a DontCare region, far away in 3D.
    gt[0].append(KittiObject(type="DontCare", bbox=np.array([500, 100, 700, 300.0])))
    det[0].append(car(x=15, z=40, bbox=(550, 150, 650, 250), score=0.999))
    j = run(gt, det)
    # 2D: swallowed by DontCare -> AP 100. BEV/3D: the devkit tests DontCare with the metric's own
    # overlap and DontCare has no 3D box, so it is a false positive ranked first: at the k-th threshold
    # precision = k / (k + 1), max-filtered to 41/42 everywhere -> AP = 100 * 41/42 = 97.619.
    assert j["Car"]["bbox"]["R40"]["0.5"] == pytest.approx([100.0] * 3)
    assert j["Car"]["bev"]["R40"]["0.5"] == pytest.approx([100 * 41 / 42] * 3, abs=1e-4)
    assert j["Car"]["3d"]["R11"]["0.5"] == pytest.approx([100 * 41 / 42] * 3, abs=1e-4)


def test_van_detected_as_car_is_ignored_truck_is_not():
    gt, det = perfect_scene(41)
    gt[0].append(car(x=8, z=30, typ="Van", bbox=(600, 100, 700, 200)))
    det[0].append(car(x=8, z=30, bbox=(600, 100, 700, 200), score=0.999))
    assert run(gt, det)["Car"]["3d"]["R40"]["0.5"] == pytest.approx([100.0] * 3)
    gt[0][-1].type = "Truck"  # not a neighbour class of Car: the detection is a false positive (41/42)
    assert run(gt, det)["Car"]["3d"]["R40"]["0.5"] == pytest.approx([100 * 41 / 42] * 3, abs=1e-4)


def test_occluded_object_counts_only_in_hard():
    gt, det = perfect_scene(41)
    gt.append([car(occ=2)])  # occlusion 2: ignored for Easy/Moderate, a missed object in Hard
    det.append([])
    j = run(gt, det)
    # Hard: 41 TPs of 42 GT -> 40 thresholds (see test_get_thresholds...), precision 1 on slots 0..39:
    # R40 = 39 / 40 = 97.5, R11 = 10 / 11 = 90.909.
    assert j["Car"]["3d"]["R40"]["0.5"] == pytest.approx([100.0, 100.0, 97.5], abs=1e-4)
    assert j["Car"]["3d"]["R11"]["0.5"] == pytest.approx([100.0, 100.0, 100 * 10 / 11], abs=1e-4)


def test_small_detection_ignored_below_min_height():
    gt, det = perfect_scene(41)
    det[0].append(car(x=-8, z=30, bbox=(0, 0, 50, 30), score=0.999))  # 30 px: < 40 (Easy), >= 25 (Mod/Hard)
    j = run(gt, det)
    want = 100 * 41 / 42
    assert j["Car"]["bbox"]["R40"]["0.5"] == pytest.approx([100.0, want, want], abs=1e-4)


def test_overlap_must_be_strictly_above_threshold():
    # 2D IoU exactly 0.5 (box of half the height inside the GT box): no match at 0.5, a match at 0.3.
    gt = [[car(bbox=(100, 100, 200, 200))] for _ in range(41)]
    det = [[car(bbox=(100, 100, 200, 150), score=0.99 - 0.001 * i)] for i in range(41)]
    assert iou_2d(gt[0][0].bbox[None], det[0][0].bbox[None])[0, 0] == 0.5
    j = run(gt, det, ious=(0.5, 0.3))
    # The 50 px detection box is still above the 40 px Easy minimum, so it is a false positive at 0.5.
    assert j["Car"]["bbox"]["R40"]["0.5"] == [0.0, 0.0, 0.0]
    assert j["Car"]["bbox"]["R40"]["0.3"] == pytest.approx([100.0] * 3)


def test_aos_halves_for_opposite_orientation():
    gt, det = perfect_scene(41)
    for d in det:
        d[0].alpha = math.pi  # (1 + cos(pi)) / 2 = 0 similarity
    j = run(gt, det)
    assert j["Car"]["aos"]["R40"]["0.5"] == pytest.approx([0.0] * 3, abs=1e-9)
    assert j["Car"]["bbox"]["R40"]["0.5"] == pytest.approx([100.0] * 3)
    det[0][0].alpha = -10  # devkit: one invalid orientation switches AOS off
    assert run(gt, det)["Car"]["aos"]["R40"]["0.5"] == [None, None, None]


def test_range_breakdown_ignores_other_bins():
    gt, det = perfect_scene(41)
    for g in gt:
        g.append(car(x=3, z=45, bbox=(600, 100, 700, 200)))  # undetected car at 45 m
    res = evaluate_kitti(LabelSet.from_objects(gt), LabelSet.from_objects(det),
                         KittiEvalConfig(classes=("Car",), iou_thresholds=(0.5,), ranges=((0, 30), (30, 50))))
    assert res.to_json("0-30")["Car"]["3d"]["R40"]["0.5"] == pytest.approx([100.0] * 3)
    assert res.to_json("30-50")["Car"]["3d"]["R40"]["0.5"] == [0.0, 0.0, 0.0]
    assert res.to_json()["Car"]["3d"]["R40"]["0.5"][0] < 60


# ---------------------------------------------------------------- slow reference of the devkit
MIN_H, MAX_OCC, MAX_TR = (40, 25, 25), (0, 1, 2), (0.15, 0.3, 0.5)


_MEMO: dict = {}


def _ov(metric, d, g, crit):
    """Overlap of detection d with ground truth g (KittiObjects); crit -1 union, 0 detection area."""
    key = (metric, id(d), id(g), crit)
    if key not in _MEMO:
        _MEMO[key] = _ov_uncached(metric, d, g, crit)
    return _MEMO[key]


def _ov_uncached(metric, d, g, crit):
    if metric == "bbox":
        iw = min(d.bbox[2], g.bbox[2]) - max(d.bbox[0], g.bbox[0])
        ih = min(d.bbox[3], g.bbox[3]) - max(d.bbox[1], g.bbox[1])
        if iw <= 0 or ih <= 0:
            return 0.0
        inter = iw * ih
        ad = (d.bbox[2] - d.bbox[0]) * (d.bbox[3] - d.bbox[1])
        ag = (g.bbox[2] - g.bbox[0]) * (g.bbox[3] - g.bbox[1])
        return inter / (ad + ag - inter) if crit == -1 else inter / ad
    bd = [*d.location, *d.dims, d.ry]
    bg = [*g.location, *g.dims, g.ry]
    inter = ref_bev_inter(bd, bg) if min(d.dims[1:]) > 0 and min(g.dims[1:]) > 0 else 0.0
    if metric == "bev":
        vd, vg = d.dims[1] * d.dims[2], g.dims[1] * g.dims[2]
    else:
        inter *= max(0.0, min(d.location[1], g.location[1]) - max(d.location[1] - d.dims[0], g.location[1] - g.dims[0]))
        vd, vg = np.prod(d.dims), np.prod(g.dims)
    if inter <= 0:
        return 0.0
    return inter / (vd + vg - inter) if crit == -1 else inter / vd


def _clean(cls, gts, dets, diff):
    ign_gt, ign_det, dc, n = [], [], [], 0
    for g in gts:
        h = g.bbox[3] - g.bbox[1]
        t = g.type.lower()
        vc = 1 if t == cls else 0 if (cls, t) in (("pedestrian", "person_sitting"), ("car", "van")) else -1
        ignore = g.occluded > MAX_OCC[diff] or g.truncated > MAX_TR[diff] or h <= MIN_H[diff]
        if vc == 1 and not ignore:
            ign_gt.append(0)
            n += 1
        elif vc == 0 or (ignore and vc == 1):
            ign_gt.append(1)
        else:
            ign_gt.append(-1)
        if t == "dontcare":
            dc.append(g)
    for d in dets:
        h = int(abs(d.bbox[1] - d.bbox[3]))
        ign_det.append(1 if h < MIN_H[diff] else 0 if d.type.lower() == cls else -1)
    return ign_gt, ign_det, dc, n


def _stats(metric, gts, dets, dc, ign_gt, ign_det, thr, compute_fp, score_thr):
    assigned = [False] * len(dets)
    below = [compute_fp and d.score < score_thr for d in dets]
    tp = fp = fn = 0
    sim = 0.0
    v = []
    for i, g in enumerate(gts):
        if ign_gt[i] == -1:
            continue
        idx, valid, maxo, ign_assigned = -1, -10000.0, 0.0, False
        for j, d in enumerate(dets):
            if ign_det[j] == -1 or assigned[j] or below[j]:
                continue
            o = _ov(metric, d, g, -1)
            if not compute_fp and o > thr and d.score > valid:
                idx, valid = j, d.score
            elif compute_fp and o > thr and (o > maxo or ign_assigned) and ign_det[j] == 0:
                maxo, idx, valid, ign_assigned = o, j, 1, False
            elif compute_fp and o > thr and valid == -10000.0 and ign_det[j] == 1:
                idx, valid, ign_assigned = j, 1, True
        if valid == -10000.0 and ign_gt[i] == 0:
            fn += 1
        elif valid != -10000.0 and (ign_gt[i] == 1 or ign_det[idx] == 1):
            assigned[idx] = True
        elif valid != -10000.0:
            tp += 1
            v.append(dets[idx].score)
            sim += (1 + math.cos(g.alpha - dets[idx].alpha)) / 2
            assigned[idx] = True
    if compute_fp:
        fp = sum(1 for j in range(len(dets)) if not (assigned[j] or ign_det[j] != 0 or below[j]))
        for c in dc:
            for j, d in enumerate(dets):
                if assigned[j] or ign_det[j] != 0 or below[j]:
                    continue
                if _ov(metric, d, c, 0) > thr:
                    assigned[j] = True
                    fp -= 1
    return tp, fp, fn, sim, v


def ref_eval(cls, metric, gt_frames, det_frames, thr, diff):
    cls = cls.lower()
    cleaned = [_clean(cls, g, d, diff) for g, d in zip(gt_frames, det_frames)]
    scores, n_gt = [], 0
    for (ig, idt, dc, n), g, d in zip(cleaned, gt_frames, det_frames):
        n_gt += n
        scores += _stats(metric, g, d, dc, ig, idt, thr, False, 0)[4]
    scores.sort(reverse=True)
    thresholds, cur = [], 0.0
    for i, s in enumerate(scores):
        lr = (i + 1) / n_gt
        rr = (i + 2) / n_gt if i < len(scores) - 1 else lr
        if (rr - cur) < (cur - lr) and i < len(scores) - 1:
            continue
        thresholds.append(s)
        cur += 1 / 40.0
    prec, aos = [0.0] * 41, [0.0] * 41
    for k, t in enumerate(thresholds):
        tp = fp = 0
        sim = 0.0
        for (ig, idt, dc, _), g, d in zip(cleaned, gt_frames, det_frames):
            a, b, _, s, _ = _stats(metric, g, d, dc, ig, idt, thr, True, t)
            tp, fp, sim = tp + a, fp + b, sim + s
        prec[k] = tp / (tp + fp)
        aos[k] = sim / (tp + fp)
    prec = [max(prec[i:]) for i in range(41)]
    aos = [max(aos[i:]) for i in range(41)]
    return sum(prec[1:]) / 40 * 100, sum(prec[::4]) / 11 * 100, sum(aos[1:]) / 40 * 100


def random_scene(seed: int, n_frames: int = 16):
    """Cluttered frames: Cars, Vans, Pedestrians, DontCare, duplicates, small boxes, score ties."""
    rng = np.random.default_rng(seed)
    types = ["Car", "Car", "Car", "Van", "Truck", "Pedestrian", "Pedestrian", "Person_sitting", "Cyclist"]
    gts, dets = [], []
    for _ in range(n_frames):
        g, d = [], []
        for _ in range(rng.integers(0, 6)):
            z = rng.uniform(5, 45)
            h = rng.uniform(20, 120)
            u = rng.uniform(0, 1000)
            v = rng.uniform(100, 250)
            o = car(x=rng.uniform(-8, 8), z=z, typ=str(rng.choice(types)), occ=int(rng.choice([0, 0, 0, 1, 2, 3])),
                    trunc=float(rng.choice([0.0, 0.0, 0.1, 0.2, 0.4, 0.7])), bbox=(u, v, u + 1.5 * h, v + h),
                    dims=(rng.uniform(1.4, 1.8), rng.uniform(0.5, 2), rng.uniform(0.6, 5)),
                    ry=rng.uniform(-3, 3), alpha=rng.uniform(-3, 3))
            g.append(o)
            for _ in range(rng.integers(0, 3)):  # zero, one or two (duplicate) detections
                jit = rng.normal(0, [0.15, 0.05, 0.3])
                bj = rng.normal(0, 4, 4)
                d.append(car(x=o.location[0] + jit[0], z=o.location[2] + jit[2], typ=str(rng.choice(
                    [o.type, o.type, o.type, "Car", "Pedestrian"])), bbox=tuple(o.bbox + bj),
                    dims=tuple(o.dims * rng.uniform(0.92, 1.08, 3)), ry=o.ry + rng.normal(0, 0.15),
                    alpha=o.alpha + rng.normal(0, 0.3), score=float(rng.choice([0.5, 0.7, 0.9, rng.uniform()]))))
        if rng.random() < 0.5:
            u = rng.uniform(0, 900)
            g.append(KittiObject(type="DontCare", bbox=np.array([u, 120, u + 200, 260.0])))
        for _ in range(rng.integers(0, 3)):  # false positives
            u = rng.uniform(0, 1000)
            h = rng.uniform(20, 80)
            d.append(car(x=rng.uniform(-8, 8), z=rng.uniform(5, 45), typ=str(rng.choice(["Car", "Pedestrian"])),
                         bbox=(u, 150, u + h, 150 + h), score=float(rng.uniform())))
        gts.append(g)
        dets.append(d)
    return gts, dets


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_scenes_match_slow_devkit_transcription(seed):
    gts, dets = random_scene(seed)
    _MEMO.clear()
    res = evaluate_kitti(LabelSet.from_objects(gts), LabelSet.from_objects(dets),
                         KittiEvalConfig(classes=("Car", "Pedestrian"), iou_thresholds=(0.5, 0.25)))
    names = ("easy", "moderate", "hard")
    for cls in ("Car", "Pedestrian"):
        for metric in ("bbox", "bev", "3d"):
            for thr, lab in ((0.5, "0.5"), (0.25, "0.25")):
                for diff in range(3):
                    r40, r11, aos40 = ref_eval(cls, metric, gts, dets, thr, diff)
                    c = res.curves[(cls, metric, lab, names[diff], None)]
                    assert c.ap_r40 == pytest.approx(r40, abs=1e-9), (cls, metric, lab, diff)
                    assert c.ap_r11 == pytest.approx(r11, abs=1e-9), (cls, metric, lab, diff)
                    if metric == "bbox":
                        assert c.aos_r40 == pytest.approx(aos40, abs=1e-9)


def test_empty_inputs():
    gt = LabelSet.from_objects([[], []])
    det = LabelSet.from_objects([[], []])
    j = evaluate_kitti(gt, det, KittiEvalConfig(classes=("Car",), iou_thresholds=(0.7,))).to_json()
    assert j["Car"]["3d"]["R40"]["0.7"] == [0.0, 0.0, 0.0]


# APs printed by the official KITTI devkit (evaluate_object.cpp, built outside the repository with
# MIN_OVERLAP = 0.5 everywhere and N_TESTIMAGES = 60, precision printed with %.12f) on the files that
# this test writes: random_scene(11, n_frames=60) through write_label_file. See docs/bench/eval.md.
DEVKIT_SAVED = {
    "Car|3d|R11": [3.609626, 9.350649, 14.551584],
    "Car|3d|R40": [3.027449, 7.980368, 14.250568],
    "Car|aos|R11": [3.934482, 10.329773, 21.460773],
    "Car|aos|R40": [3.305954, 9.415946, 20.921272],
    "Car|bbox|R11": [3.99449, 10.472258, 21.866391],
    "Car|bbox|R40": [3.362795, 9.562962, 21.338609],
    "Car|bev|R11": [3.609626, 9.350649, 14.551584],
    "Car|bev|R40": [3.027449, 7.980368, 14.250568],
    "Cyclist|3d|R11": [0.0, 0.0, 0.0],
    "Cyclist|aos|R11": [4.229735, 4.229735, 4.229735],
    "Cyclist|bbox|R11": [4.545455, 4.545455, 4.545455],
    "Cyclist|bbox|R40": [0.0, 0.0, 0.0],
    "Pedestrian|3d|R11": [2.020202, 1.398601, 1.948052],
    "Pedestrian|3d|R40": [0.555556, 0.581984, 1.327839],
    "Pedestrian|aos|R11": [2.243302, 3.224252, 7.469004],
    "Pedestrian|aos|R40": [0.954865, 2.643369, 5.874098],
    "Pedestrian|bbox|R11": [2.272727, 3.305785, 7.620321],
    "Pedestrian|bbox|R40": [0.965909, 2.70751, 6.002401],
    "Pedestrian|bev|R11": [2.020202, 1.398601, 2.997003],
    "Pedestrian|bev|R40": [0.555556, 0.874811, 1.648352],
}


def test_matches_saved_official_devkit_values(tmp_path):
    from plot_train.data.kitti.labels import write_label_file
    from plot_train.eval.labelset import load_label_folder

    gts, dets = random_scene(11, n_frames=60)
    names = [f"{i:06d}" for i in range(60)]
    for name, g, d in zip(names, gts, dets):
        write_label_file(tmp_path / "gt" / f"{name}.txt", g)
        write_label_file(tmp_path / "pred" / f"{name}.txt", d)
    gt = load_label_folder(tmp_path / "gt", names, detections=False)
    det = load_label_folder(tmp_path / "pred", names, detections=True)
    j = evaluate_kitti(gt, det, KittiEvalConfig(classes=("Car", "Pedestrian", "Cyclist"),
                                                iou_thresholds=(0.5,))).to_json()
    for key, want in DEVKIT_SAVED.items():
        cls, metric, recall = key.split("|")
        assert j[cls][metric][recall]["0.5"] == pytest.approx(want, abs=1e-4), key


def test_recall_curve_of_the_occluded_scene():
    gt, det = perfect_scene(41)
    gt.append([car(occ=2)])
    det.append([])
    res = evaluate_kitti(LabelSet.from_objects(gt), LabelSet.from_objects(det),
                         KittiEvalConfig(classes=("Car",), iou_thresholds=(0.5,)))
    hard = res.curves[("Car", "3d", "0.5", "hard", None)]
    # 40 thresholds (score 30 skipped, see above): recall k/42 at each, ending at 41/42.
    assert hard.recall.size == 40 and hard.recall[-1] == pytest.approx(41 / 42) and hard.n_gt == 42
    assert res.curves[("Car", "3d", "0.5", "easy", None)].recall[-1] == 1.0
