"""Label accuracy (nuScenes-style AP2D / AOE / ASE): hand-derived scenes and a loop reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plot_train.data.kitti.objects import KittiObject
from plot_train.eval.label_accuracy import (
    LabelAccuracyConfig,
    evaluate_label_accuracy,
    moving_from_tracks,
    yaw_diff,
)
from plot_train.eval.labelset import LabelSet


def obj(x, z, ry=0.0, dims=(1.5, 1.6, 4.0), score=None, typ="Car"):
    return KittiObject(type=typ, bbox=np.array([0, 0, 10, 10.0]), dims=np.array(dims), location=np.array([x, 1.5, z]),
                       ry=ry, score=score)


def table(gt_frames, pred_frames, moving=None, **kw):
    cfg = LabelAccuracyConfig(classes=("Car",), **kw)
    return evaluate_label_accuracy(LabelSet.from_objects(gt_frames), LabelSet.from_objects(pred_frames), cfg,
                                   gt_moving=moving)["Car"]


def test_perfect_labels():
    # Every GT found at distance 0: precision 1 at every recall -> AP = (1 - 0.1) / 0.9 = 100 %.
    gt = [[obj(0, 10), obj(5, 30)], [obj(-3, 50)]]
    pred = [[obj(0, 10, score=0.9), obj(5, 30, score=0.8)], [obj(-3, 50, score=0.7)]]
    t = table(gt, pred)
    assert t["all"]["all"].ap2d == pytest.approx(100.0)
    assert t["all"]["all"].aoe == pytest.approx(0.0) and t["all"]["all"].ase == pytest.approx(0.0, abs=1e-12)
    assert t["all"]["near"].n_gt == 1 and t["all"]["mid"].n_gt == 1 and t["all"]["far"].n_gt == 1
    # A bin without ground truth has no defined accuracy.
    empty = table([[obj(0, 10)]], [[obj(0, 10, score=0.9)]])["all"]["far"]
    assert math.isnan(empty.ap2d) and math.isnan(empty.aoe) and empty.n_gt == 0


def test_half_recall():
    # 2 GT, 1 perfect prediction: rec = [0.5], prec = [1] -> interpolated precision 1 on recall bins 0..50,
    # 0 on 51..100. Bins 11..100 are kept (90): 40 ones -> mean of (p - 0.1)+ = 40 * 0.9 / 90 = 0.4,
    # / 0.9 -> 44.444 %.
    gt = [[obj(0, 10), obj(5, 15)]]
    pred = [[obj(0, 10, score=0.9)]]
    assert table(gt, pred)["all"]["all"].ap2d == pytest.approx(100 * 0.4 / 0.9)


def test_distance_thresholds_are_averaged():
    # Every label 1.5 m off: a match only at 2 and 4 m -> AP = (0 + 0 + 100 + 100) / 4 = 50 %.
    gt = [[obj(0, 10)], [obj(0, 20)]]
    pred = [[obj(1.5, 10, score=0.9)], [obj(0, 21.5, score=0.8)]]
    a = table(gt, pred)["all"]["all"]
    assert a.ap2d == pytest.approx(50.0)
    assert a.ap_per_threshold == pytest.approx({"0.5": 0.0, "1.0": 0.0, "2.0": 100.0, "4.0": 100.0})


def test_aoe_and_ase():
    # yaw off by 0.3 rad; dims scaled by 0.9 on each axis: aligned IoU = 0.9^3 = 0.729 -> ASE 0.271.
    gt = [[obj(0, 10, ry=3.0)], [obj(0, 20, ry=-3.0)]]
    pred = [[obj(0, 10, ry=3.0 - 0.3, dims=(1.35, 1.44, 3.6), score=0.9)],
            [obj(0, 20, ry=-3.0 + 0.3, dims=(1.35, 1.44, 3.6), score=0.8)]]
    a = table(gt, pred)["all"]["all"]
    assert a.aoe == pytest.approx(0.3)
    assert a.ase == pytest.approx(1 - 0.729)
    assert yaw_diff(np.array([3.1]), np.array([-3.1]))[0] == pytest.approx(2 * math.pi - 6.2)  # wraps


def test_static_split_drops_moving_objects_and_their_labels():
    gt = [[obj(0, 10), obj(6, 12)]]
    pred = [[obj(0, 10, score=0.9), obj(6, 12, score=0.8)]]
    t = table(gt, pred, moving=np.array([False, True]))
    assert t["static"]["all"].n_gt == 1 and t["static"]["all"].n_pred == 1
    assert t["static"]["all"].ap2d == pytest.approx(100.0)
    # Without the moving one's label, "all" has half recall, see test_half_recall.
    t2 = table(gt, [[obj(0, 10, score=0.9)]], moving=np.array([False, True]))
    assert t2["all"]["all"].ap2d == pytest.approx(100 * 0.4 / 0.9)
    assert t2["static"]["all"].ap2d == pytest.approx(100.0)


def test_moving_from_tracks():
    flags = moving_from_tracks({1: [(0, 1, 10), (0.5, 1, 10.5)], 2: [(0, 1, 10), (2.5, 1, 10)]}, 2.0)
    assert flags == {1: False, 2: True}


# ---------------------------------------------------------- loop reference of the nuScenes devkit
def ref_ap_tp(gt, pred, th):
    """nuScenes accumulate + calc_ap + calc_tp written with plain loops (gt/pred: lists of (frame, x, z, ry, dims, s))."""
    order = sorted(range(len(pred)), key=lambda i: (pred[i][5], i))[::-1]
    taken, tp, fp, conf, errs = set(), [], [], [], []
    for i in order:
        f, x, z, ry, dims, s = pred[i]
        best, bj = math.inf, None
        for j, (gf, gx, gz, _, _, _) in enumerate(gt):
            if gf == f and j not in taken:
                d = math.hypot(gx - x, gz - z)
                if d < best:
                    best, bj = d, j
        if best < th:
            taken.add(bj)
            tp.append(1)
            fp.append(0)
            g = gt[bj]
            dd = (g[3] - ry + math.pi) % (2 * math.pi) - math.pi
            inter = np.prod(np.minimum(g[4], dims))
            errs.append((abs(dd), 1 - inter / (np.prod(g[4]) + np.prod(dims) - inter), s))
        else:
            tp.append(0)
            fp.append(1)
        conf.append(s)
    if not errs:
        return 0.0, 1.0, 1.0
    tpc, fpc = np.cumsum(tp), np.cumsum(fp)
    prec, rec = tpc / (tpc + fpc), tpc / len(gt)
    ri = np.linspace(0, 1, 101)
    p = np.interp(ri, rec, prec, right=0)
    c = np.interp(ri, rec, np.array(conf), right=0)
    ap = float(np.mean(np.clip(p[11:] - 0.1, 0, None))) / 0.9
    nz = np.nonzero(c)[0]
    last = nz[-1] if nz.size else 0
    outs = []
    for k in range(2):
        run = np.cumsum([e[k] for e in errs]) / np.arange(1, len(errs) + 1)
        mc = np.array([e[2] for e in errs])
        res = np.interp(c[::-1], mc[::-1], run[::-1])[::-1]
        outs.append(1.0 if last < 11 else float(np.mean(res[11:last + 1])))
    return ap, outs[0], outs[1]


@pytest.mark.parametrize("seed", [0, 1])
def test_random_sets_match_loop_reference(seed):
    rng = np.random.default_rng(seed)
    gt_frames, pred_frames, gt_l, pr_l = [], [], [], []
    for f in range(15):
        g, p = [], []
        for _ in range(rng.integers(0, 6)):
            x, z, ry = rng.uniform(-10, 10), rng.uniform(5, 60), rng.uniform(-3, 3)
            dims = rng.uniform(1, 4, 3)
            g.append(obj(x, z, ry, dims))
            gt_l.append((f, x, z, ry, dims, 0))
            if rng.random() < 0.8:
                px, pz = x + rng.normal(0, 1.0), z + rng.normal(0, 1.5)
                pry, pd, s = ry + rng.normal(0, 0.4), dims * rng.uniform(0.8, 1.2, 3), float(rng.choice([0.5, rng.uniform()]))
                p.append(obj(px, pz, pry, pd, score=s))
                pr_l.append((f, px, pz, pry, pd, s))
        for _ in range(rng.integers(0, 2)):
            px, pz, s = rng.uniform(-10, 10), rng.uniform(5, 60), float(rng.uniform())
            p.append(obj(px, pz, 0.0, (1.5, 1.6, 4.0), score=s))
            pr_l.append((f, px, pz, 0.0, np.array([1.5, 1.6, 4.0]), s))
        gt_frames.append(g)
        pred_frames.append(p)
    a = table(gt_frames, pred_frames)["all"]["all"]
    aps = []
    for th in (0.5, 1.0, 2.0, 4.0):
        ap, aoe, ase = ref_ap_tp(gt_l, pr_l, th)
        aps.append(ap)
        if th == 2.0:
            assert a.aoe == pytest.approx(aoe, abs=1e-12)
            assert a.ase == pytest.approx(ase, abs=1e-12)
    assert a.ap2d == pytest.approx(100 * np.mean(aps), abs=1e-9)
    assert 5 < a.ap2d < 95  # a non-trivial scene
