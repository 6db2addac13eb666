"""Accuracy of 3D labels without training (the paper's label-accuracy table), nuScenes-style.

Definitions follow the nuScenes detection devkit (``nuscenes/eval/detection/algo.py``
``accumulate`` / ``calc_ap`` / ``calc_tp`` and ``eval/common/utils.py``), with the ground plane of
the KITTI camera frame, (x, z), in place of nuScenes' global (x, y):

* Matching, per class and distance threshold: predictions in descending score (ties: the later
  one first, as ``sorted(...)[::-1]`` does), each takes the nearest untaken ground truth of its
  frame by BEV centre distance; a match needs distance < threshold (strict).
* AP2D: precision at 101 recall points (``np.interp(linspace(0, 1, 101), rec, prec, right=0)``),
  the bins above min_recall = 0.1 kept, min_precision = 0.1 subtracted and clipped, mean divided by
  0.9; averaged over the thresholds 0.5, 1, 2, 4 m (nuScenes ``dist_ths``). "AP2D" is this
  centre-distance AP on the ground plane: it needs no box overlap, which is the point for labels
  whose position is good but whose extent is not yet.
* AOE: |ry_gt - ry_pred| wrapped to [0, pi] (rad); ASE: 1 - IoU of the two boxes after aligning
  centre and orientation, i.e. prod(min(dims)) / union volume. Both at the 2 m threshold
  (nuScenes ``dist_th_tp``), as the running mean over true positives re-sampled at the recall
  points and averaged from recall 0.1 to the largest recall reached (``calc_tp``); 1.0 if that
  range is empty.
* Splits: distance bins (defaults near 0-20, mid 20-40, far 40+ m) filter ground truth and
  predictions each by its own BEV distance sqrt(x^2 + z^2), as nuScenes filters both by range.
  static: ground truth flagged moving is removed, and so is every prediction whose nearest
  ground truth (within the largest distance threshold) is a moving one, so that a correct label
  of a moving object is neither a hit nor a false positive there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from plot_train.eval.labelset import LabelSet

NUSCENES_DIST_THS = (0.5, 1.0, 2.0, 4.0)  # m, nuScenes detection config
DIST_TH_TP = 2.0  # m
MIN_RECALL = 0.1
MIN_PRECISION = 0.1
N_RECALL = 101
DEFAULT_BINS = (("near", 0.0, 20.0), ("mid", 20.0, 40.0), ("far", 40.0, math.inf))


@dataclass
class LabelAccuracyConfig:
    """Classes, thresholds and splits of the label-accuracy table.

    Fields:
        classes: class names (compared case-insensitively).
        dist_ths: BEV centre-distance thresholds in metres, AP averaged over them.
        dist_th_tp: threshold of the true-positive errors (AOE, ASE).
        bins: (name, low, high) distance bins in metres, [low, high).
        moving_threshold: metres; used by :func:`moving_from_tracks`.
    """

    classes: tuple[str, ...] = ("Car", "Pedestrian")
    dist_ths: tuple[float, ...] = NUSCENES_DIST_THS
    dist_th_tp: float = DIST_TH_TP
    bins: tuple[tuple[str, float, float], ...] = DEFAULT_BINS
    moving_threshold: float = 2.0


@dataclass
class ClassAccuracy:
    """AP2D (%), AOE (rad), ASE (1 - aligned IoU) and counts of one class and split."""

    ap2d: float
    aoe: float
    ase: float
    n_gt: int
    n_pred: int
    ap_per_threshold: dict = field(default_factory=dict)


def yaw_diff(a: np.ndarray, b: np.ndarray, period: float = 2 * np.pi) -> np.ndarray:
    """|a - b| wrapped to [0, period/2] (nuScenes ``angle_diff``), radians."""
    d = (np.asarray(a) - np.asarray(b) + period / 2) % period - period / 2
    d = np.where(d > np.pi, d - 2 * np.pi, d)
    return np.abs(d)


def aligned_iou(dims_a: np.ndarray, dims_b: np.ndarray) -> np.ndarray:
    """IoU of boxes of dims (h, w, l) (N, 3) with centres and orientations aligned (nuScenes ``scale_iou``)."""
    inter = np.prod(np.minimum(dims_a, dims_b), axis=-1)
    union = np.prod(dims_a, axis=-1) + np.prod(dims_b, axis=-1) - inter
    return inter / union


def _cummean(x: np.ndarray) -> np.ndarray:
    """nuScenes ``cummean``: running mean ignoring NaN; all NaN -> ones."""
    if np.isnan(x).all():
        return np.ones_like(x)
    s = np.nancumsum(x)
    c = np.cumsum(~np.isnan(x))
    return np.divide(s, c, out=np.zeros_like(s), where=c != 0)


@dataclass
class _Curve:
    precision: np.ndarray
    confidence: np.ndarray
    errors: dict  # name -> (101,) resampled running mean

    @property
    def max_recall_ind(self) -> int:
        nz = np.nonzero(self.confidence)[0]
        return int(nz[-1]) if nz.size else 0


def _no_predictions() -> _Curve:
    return _Curve(np.zeros(N_RECALL), np.zeros(N_RECALL), {"aoe": np.ones(N_RECALL), "ase": np.ones(N_RECALL)})


def _match(gt_xz, gt_frame, pred_xz, pred_frame, pred_score, th):
    """Greedy nuScenes matching; returns (is_tp (P_sorted,), conf (P_sorted,), gt index per TP, pred index per TP)."""
    order = np.lexsort((np.arange(pred_score.size), pred_score))[::-1]
    by_frame: dict[int, np.ndarray] = {}
    for f in np.unique(gt_frame):
        by_frame[int(f)] = np.nonzero(gt_frame == f)[0]
    taken = np.zeros(gt_frame.size, dtype=bool)
    is_tp = np.zeros(order.size, dtype=bool)
    tp_gt, tp_pred = [], []
    for k, p in enumerate(order):
        cand = by_frame.get(int(pred_frame[p]))
        if cand is None:
            continue
        free = cand[~taken[cand]]
        if free.size == 0:
            continue
        d = np.hypot(gt_xz[free, 0] - pred_xz[p, 0], gt_xz[free, 1] - pred_xz[p, 1])
        j = int(np.argmin(d))  # first minimum, as the strict '<' scan does
        if d[j] < th:
            taken[free[j]] = True
            is_tp[k] = True
            tp_gt.append(free[j])
            tp_pred.append(p)
    return order, is_tp, np.array(tp_gt, dtype=np.int64), np.array(tp_pred, dtype=np.int64)


def _accumulate(gt: LabelSet, pred: LabelSet, th: float) -> _Curve:
    npos = len(gt)
    if npos == 0:
        return _no_predictions()
    gxz, pxz = gt.box7[:, [0, 2]], pred.box7[:, [0, 2]]
    order, is_tp, tg, tpi = _match(gxz, gt.frame, pxz, pred.frame, pred.score, th)
    if tg.size == 0:
        return _no_predictions()
    tp = np.cumsum(is_tp).astype(float)
    fp = np.cumsum(~is_tp).astype(float)
    conf = pred.score[order]
    prec = tp / (fp + tp)
    rec = tp / float(npos)
    rec_interp = np.linspace(0, 1, N_RECALL)
    prec_i = np.interp(rec_interp, rec, prec, right=0)
    conf_i = np.interp(rec_interp, rec, conf, right=0)
    match_conf = pred.score[tpi]
    errs = {
        "aoe": yaw_diff(gt.box7[tg, 6], pred.box7[tpi, 6]),
        "ase": 1.0 - aligned_iou(gt.box7[tg, 3:6], pred.box7[tpi, 3:6]),
    }
    out = {}
    for k, v in errs.items():
        tmp = _cummean(v)
        out[k] = np.interp(conf_i[::-1], match_conf[::-1], tmp[::-1])[::-1]
    return _Curve(prec_i, conf_i, out)


def _calc_ap(c: _Curve) -> float:
    prec = np.copy(c.precision)[round(100 * MIN_RECALL) + 1:]
    prec -= MIN_PRECISION
    prec[prec < 0] = 0
    return float(np.mean(prec)) / (1.0 - MIN_PRECISION)


def _calc_tp(c: _Curve, name: str) -> float:
    first = round(100 * MIN_RECALL) + 1
    last = c.max_recall_ind
    if last < first:
        return 1.0
    return float(np.mean(c.errors[name][first:last + 1]))


def class_accuracy(gt: LabelSet, pred: LabelSet, config: LabelAccuracyConfig) -> ClassAccuracy:
    """AP2D / AOE / ASE of one class (gt and pred already restricted to it and to the split).

    With no ground truth in the split the metrics are undefined: NaN (JSON null, "-" in tables).
    """
    if len(gt) == 0:
        nan = float("nan")
        return ClassAccuracy(nan, nan, nan, 0, len(pred), {str(k): nan for k in config.dist_ths})
    per = {}
    tp_curve = None
    for th in config.dist_ths:
        c = _accumulate(gt, pred, th)
        per[th] = 100.0 * _calc_ap(c)
        if th == config.dist_th_tp:
            tp_curve = c
    if tp_curve is None:
        tp_curve = _accumulate(gt, pred, config.dist_th_tp)
    return ClassAccuracy(ap2d=float(np.mean(list(per.values()))), aoe=_calc_tp(tp_curve, "aoe"),
                         ase=_calc_tp(tp_curve, "ase"), n_gt=len(gt), n_pred=len(pred),
                         ap_per_threshold={str(k): v for k, v in per.items()})


def evaluate_label_accuracy(gt: LabelSet, pred: LabelSet, config: LabelAccuracyConfig | None = None,
                            gt_moving: np.ndarray | None = None) -> dict:
    """The label-accuracy table: ``{class: {"all"|"static": {bin: ClassAccuracy}}}``.

    Args:
        gt, pred: labels of the same frames; predictions need scores (give pseudo-labels a
            constant score if they have none: AP then follows file order).
        config: classes, thresholds, bins.
        gt_moving: (len(gt),) bool, True for ground truth that moves more than the moving
            threshold over its window (see :func:`moving_from_tracks`); without it only "all".
    Bins include "all" (every distance) besides the configured ones.
    """
    config = config or LabelAccuracyConfig()
    if np.isnan(pred.score).any():
        raise ValueError("predictions without score; give label files a score column or a default score")
    gtype, ptype = gt.type_lower, pred.type_lower
    gdist = np.hypot(gt.box7[:, 0], gt.box7[:, 2])
    pdist = np.hypot(pred.box7[:, 0], pred.box7[:, 2])
    bins = [("all", 0.0, math.inf)] + list(config.bins)
    out: dict = {}
    for cls in config.classes:
        gmask = gtype == cls.lower()
        pmask = ptype == cls.lower()
        motions = {"all": (gmask, pmask)}
        if gt_moving is not None:
            moving = np.asarray(gt_moving, dtype=bool)
            if moving.shape != (len(gt),):
                raise ValueError(f"gt_moving has shape {moving.shape}, expected ({len(gt)},)")
            drop = _near_moving(gt, pred, gmask, pmask, moving, max(config.dist_ths))
            motions["static"] = (gmask & ~moving, pmask & ~drop)
        out[cls] = {}
        for mname, (gm, pm) in motions.items():
            out[cls][mname] = {}
            for bname, lo, hi in bins:
                g = gt.subset(gm & (gdist >= lo) & (gdist < hi))
                p = pred.subset(pm & (pdist >= lo) & (pdist < hi))
                out[cls][mname][bname] = class_accuracy(g, p, config)
    return out


def _near_moving(gt, pred, gmask, pmask, moving, radius) -> np.ndarray:
    """Predictions whose nearest same-class ground truth (within ``radius``) is moving."""
    drop = np.zeros(len(pred), dtype=bool)
    gi = np.nonzero(gmask)[0]
    for p in np.nonzero(pmask)[0]:
        cand = gi[gt.frame[gi] == pred.frame[p]]
        if cand.size == 0:
            continue
        d = np.hypot(gt.box7[cand, 0] - pred.box7[p, 0], gt.box7[cand, 2] - pred.box7[p, 2])
        j = int(np.argmin(d))
        drop[p] = bool(d[j] < radius and moving[cand[j]])
    return drop


def moving_from_tracks(positions_world: dict, threshold: float = 2.0) -> dict:
    """Which tracks move: the largest BEV distance of a track's positions from its first one.

    Args:
        positions_world: ``{track_id: (T, 3) positions}`` in a world frame (camera-0 frame of
            the window, metres; ego motion removed), in time order.
        threshold: metres; a track is moving when it gets farther than this from its start.
    Returns:
        ``{track_id: bool}``.
    """
    out = {}
    for tid, pos in positions_world.items():
        p = np.asarray(pos, dtype=np.float64).reshape(-1, 3)
        d = np.hypot(p[:, 0] - p[0, 0], p[:, 2] - p[0, 2]) if len(p) else np.zeros(0)
        out[tid] = bool(d.size and d.max() > threshold)
    return out


def _num(v: float) -> float | None:
    return None if not np.isfinite(v) else round(float(v), 4)


def accuracy_to_json(table: dict) -> dict:
    """Plain-JSON form of :func:`evaluate_label_accuracy`'s table (undefined values are null)."""
    return {cls: {m: {b: {"AP2D": _num(a.ap2d), "AOE": _num(a.aoe), "ASE": _num(a.ase),
                          "n_gt": a.n_gt, "n_pred": a.n_pred,
                          "AP_per_threshold": {k: _num(v) for k, v in a.ap_per_threshold.items()}}
                      for b, a in bins.items()} for m, bins in motions.items()}
            for cls, motions in table.items()}
