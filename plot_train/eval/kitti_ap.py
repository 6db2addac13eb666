"""KITTI object AP (2D box, BEV, 3D, AOS; R40 and R11), identical to the official devkit.

Protocol (KITTI object devkit ``evaluate_object.cpp`` / ``evaluate_object_3d_offline.cpp``; the
Python port ``kitti-object-eval-python/eval.py`` used by OpenPCDet and MonoDETR agrees):

* ``cleanData``: a ground truth of the evaluated class is valid (flag 0) unless its occlusion
  exceeds MAX_OCCLUSION = 0/1/2, its truncation exceeds MAX_TRUNCATION = 0.15/0.3/0.5 or its
  2D height is <= MIN_HEIGHT = 40/25/25 px (Easy/Moderate/Hard); then it is ignored (flag 1).
  The neighbouring classes Van (for Car) and Person_sitting (for Pedestrian) are ignored
  (flag 1); every other class, Truck and Cyclist's neighbours included, is flag -1 (neither
  counted nor able to absorb detections). Class names compare case-insensitively.
* A detection of any class whose (integer-truncated) 2D height is below MIN_HEIGHT is ignored
  (flag 1: it may absorb a ground truth but is never a false positive); otherwise a detection
  of the class is flag 0 and others -1.
* DontCare: an unassigned detection (flag 0, not below the score threshold) whose overlap with
  a DontCare region, divided by the detection's own area / volume (criterion 0), is above the
  threshold is not a false positive. The devkit tests this with the metric's own overlap; the
  DontCare rows carry no 3D box (location -1000, dims -1) so in practice this acts on 2D only.
* Score thresholds: the scores of the true positives of a matching without threshold, sorted
  descending, sampled by ``getThresholds`` for 41 recall points; precision at each, then
  precision[i] = max(precision[i:]) (41 slots, zeros after the last threshold).
* AP R11 = mean of precision[0, 4, ..., 40]; AP R40 = mean of precision[1..40]; AOS likewise
  from the orientation similarity (2D metric only; skipped, as by the devkit, when any
  detection has alpha = -10).

Range breakdown (not in the devkit): a ground truth whose BEV distance sqrt(x^2 + z^2) lies
outside [low, high) m is ignored (flag 1, like a too-hard object), and a detection outside it is
ignored (flag 1, like a too-small detection), so that neither side is punished at a bin border.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from plot_train.data.kitti.objects import KittiObject
from plot_train.eval import kitti_match
from plot_train.eval.ap_result import APResult, Triple
from plot_train.eval.labelset import LabelSet
from plot_train.geometry.iou import pairwise_overlap

DIFFICULTIES = ("easy", "moderate", "hard")
MIN_HEIGHT = (40.0, 25.0, 25.0)  # px, devkit MIN_HEIGHT
MAX_OCCLUSION = (0, 1, 2)  # devkit MAX_OCCLUSION
MAX_TRUNCATION = (0.15, 0.3, 0.5)  # devkit MAX_TRUNCATION
N_SAMPLE_PTS = 41  # devkit N_SAMPLE_PTS
NEIGHBOURS = {"car": ("van",), "pedestrian": ("person_sitting",)}  # devkit cleanData
METRICS = ("bbox", "bev", "3d")  # AOS rides on bbox
_METRIC_NAME = {"bbox": "2d", "bev": "bev", "3d": "3d"}  # config / devkit name -> APResult's
DEFAULT_RANGES = ((0.0, 30.0), (30.0, 50.0), (50.0, math.inf))


@dataclass
class KittiEvalConfig:
    """What to evaluate.

    Fields:
        classes: class names as in the label files (Car, Pedestrian, Cyclist, ...).
        iou_thresholds: overlap thresholds, the same for every metric (a match needs strictly more).
        iou_labels: how each threshold is written in reports (e.g. the user's "0.5"); defaults to
            ``str(threshold)``.
        metrics: subset of ("bbox", "bev", "3d").
        ranges: BEV-distance bins in metres for the range breakdown, or None.
        class_iou: optional per-class override ``{class: ((threshold, label), ...)}``, e.g. the
            official set ``{"Car": ((0.7, "0.7"),), "Pedestrian": ((0.5, "0.5"),)}``.
    """

    classes: tuple[str, ...] = ("Car", "Pedestrian")
    iou_thresholds: tuple[float, ...] = (0.5, 0.3)
    iou_labels: tuple[str, ...] | None = None
    metrics: tuple[str, ...] = METRICS
    ranges: tuple[tuple[float, float], ...] | None = None
    class_iou: dict | None = None

    def thresholds_for(self, cls: str) -> list[tuple[float, str]]:
        """(threshold, label) pairs evaluated for ``cls``."""
        if self.class_iou and cls in self.class_iou:
            return [(float(t), str(lab)) for t, lab in self.class_iou[cls]]
        return list(zip(self.iou_thresholds, self.iou_labels))

    def __post_init__(self) -> None:
        self.classes = tuple(self.classes)
        self.iou_thresholds = tuple(float(t) for t in self.iou_thresholds)
        if self.iou_labels is None:
            self.iou_labels = tuple(str(t) for t in self.iou_thresholds)
        if len(self.iou_labels) != len(self.iou_thresholds):
            raise ValueError("iou_labels and iou_thresholds differ in length")
        bad = [m for m in self.metrics if m not in METRICS]
        if bad:
            raise ValueError(f"unknown metrics {bad}; choose from {METRICS}")


@dataclass
class CurveResult:
    """41-point curves of one class / metric / IoU / difficulty (/ range)."""

    precision: np.ndarray  # (41,) after the devkit's max filter
    aos: np.ndarray | None  # (41,) or None
    thresholds: np.ndarray  # the sampled score thresholds (<= 41)
    n_gt: int
    recall: np.ndarray | None = None  # (k,) recall tp / (tp + fn) at each sampled threshold

    @property
    def ap_r40(self) -> float:
        return float(self.precision[1:].sum() / 40.0 * 100.0)

    @property
    def ap_r11(self) -> float:
        return float(self.precision[::4].sum() / 11.0 * 100.0)

    @property
    def aos_r40(self) -> float | None:
        return None if self.aos is None else float(self.aos[1:].sum() / 40.0 * 100.0)

    @property
    def aos_r11(self) -> float | None:
        return None if self.aos is None else float(self.aos[::4].sum() / 11.0 * 100.0)


@dataclass
class KittiEvalResult:
    """All curves; ``curves[(class, metric, iou_label, difficulty, range_label)]``.

    Read AP values with :meth:`ap` (or :meth:`ap_result` for the whole typed table).
    """

    config: KittiEvalConfig
    curves: dict = field(default_factory=dict)

    def ap_result(self, range_label: str | None = None) -> APResult:
        """AP in percent of every class / metric / IoU / recall sampling of one range bin (None: all)."""
        metrics = [m for m in ("3d", "bev", "bbox") if m in self.config.metrics]
        names = [_METRIC_NAME[m] for m in metrics] + (["aos"] if "bbox" in self.config.metrics else [])
        ious, values = {}, {}
        for cls in self.config.classes:
            ious[cls] = tuple(self.config.thresholds_for(cls))
            for metric in metrics:
                for _, lab in ious[cls]:
                    cs = [self.curves[(cls, metric, lab, d, range_label)] for d in DIFFICULTIES]
                    values[(cls, _METRIC_NAME[metric], "R40", lab)] = tuple(_r(c.ap_r40) for c in cs)
                    values[(cls, _METRIC_NAME[metric], "R11", lab)] = tuple(_r(c.ap_r11) for c in cs)
                    if metric == "bbox":
                        values[(cls, "aos", "R40", lab)] = tuple(_r(c.aos_r40) for c in cs)
                        values[(cls, "aos", "R11", lab)] = tuple(_r(c.aos_r11) for c in cs)
        return APResult(tuple(self.config.classes), tuple(names), ious, values)

    def ap(self, cls: str, metric: str, iou: float, recall: str, range_label: str | None = None) -> Triple:
        """(easy, moderate, hard) AP in percent; see :meth:`APResult.ap` for the names."""
        return self.ap_result(range_label).ap(cls, metric, iou, recall)

    def to_json(self, range_label: str | None = None) -> dict:
        """``{class: {"3d"|"bev"|"bbox"|"aos": {"R40"|"R11": {iou_label: [easy, mod, hard]}}}}`` in %
        (:meth:`APResult.to_json`)."""
        return self.ap_result(range_label).to_json()


def _r(v: float | None) -> float | None:
    if v is None or not np.isfinite(v):
        return None
    return round(float(v), 4)


def get_thresholds(scores: np.ndarray, n_gt: int, n_sample_pts: int = N_SAMPLE_PTS) -> np.ndarray:
    """The devkit's ``getThresholds``: scores giving (about) linearly spaced recall.

    Scores are sorted descending; score i is skipped when the recall after the next score,
    (i + 2) / n_gt, is closer to the current recall step than (i + 1) / n_gt is (the last score is
    always kept); each kept score advances the recall step by 1 / (n_sample_pts - 1). With fewer
    than 40 ground truths every true positive becomes a threshold, so fewer than 41 points exist
    and R40 counts the missing ones as precision 0 (one perfect detection of one object: R40 0,
    R11 1/11). The float arithmetic follows the C++ code step by step.
    """
    v = np.sort(np.asarray(scores, dtype=np.float64))[::-1]
    out = []
    current = 0.0
    step = 1.0 / (n_sample_pts - 1.0)
    n = len(v)
    ng = float(n_gt)
    for i in range(n):
        l_recall = (i + 1) / ng if ng else math.inf
        r_recall = ((i + 2) / ng if ng else math.inf) if i < n - 1 else l_recall
        if (r_recall - current) < (current - l_recall) and i < n - 1:
            continue
        out.append(v[i])
        current += step
    return np.asarray(out, dtype=np.float64)


def _pairs_same_frame(frame_a: np.ndarray, frame_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All (i, j) with frame_a[i] == frame_b[j], without a loop over frames."""
    if frame_a.size == 0 or frame_b.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    order_b = np.argsort(frame_b, kind="stable")
    fb = frame_b[order_b]
    start = np.searchsorted(fb, frame_a, side="left")
    stop = np.searchsorted(fb, frame_a, side="right")
    cnt = stop - start
    ia = np.repeat(np.arange(frame_a.size), cnt)
    offs = np.arange(ia.size) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    jb = order_b[np.repeat(start, cnt) + offs]
    return ia, jb


def _overlap_input(ls: LabelSet, metric: str, rows: np.ndarray) -> np.ndarray:
    return ls.bbox[rows] if metric == "bbox" else ls.box7[rows]


def evaluate_kitti(gt: LabelSet, det: LabelSet, config: KittiEvalConfig | None = None) -> KittiEvalResult:
    """KITTI AP of detections against ground truth over a set of frames.

    Args:
        gt: ground-truth labels (DontCare rows included); det: detections with scores. Both must
            index the same frames (``frame`` values index the same frame list).
        config: classes, IoU thresholds, metrics, optional range bins.
    Returns:
        a :class:`KittiEvalResult`; ``to_json()`` gives the issue's JSON in percent.
    """
    config = config or KittiEvalConfig()
    if gt.num_frames and det.num_frames and gt.num_frames != det.num_frames:
        raise ValueError(f"ground truth has {gt.num_frames} frames, detections {det.num_frames}")
    result = KittiEvalResult(config)
    gt_type = gt.type_lower
    det_type = det.type_lower
    det_score = det.score.astype(np.float64)
    if np.isnan(det_score).any():
        raise ValueError("detections without score (NaN); every detection needs a score")
    # Devkit: AOS is not evaluated if at least one orientation is invalid (alpha = -10).
    compute_aos = not bool(np.any(det.alpha == -10))
    gt_height = gt.bbox[:, 3] - gt.bbox[:, 1]
    det_height = np.trunc(np.abs(det.bbox[:, 1] - det.bbox[:, 3]))  # devkit: int32_t height
    is_dc = gt_type == "dontcare"
    max_min_height = max(MIN_HEIGHT)

    range_bins: list[tuple[str | None, tuple[float, float] | None]] = [(None, None)]
    if config.ranges:
        range_bins += [(range_label(r), r) for r in config.ranges]
    gt_dist = np.hypot(gt.box7[:, 0], gt.box7[:, 2])
    det_dist = np.hypot(det.box7[:, 0], det.box7[:, 2])

    # Same-frame pairs: detections x non-DontCare GT, and detections x DontCare.
    dc_rows = np.nonzero(is_dc)[0]
    dci, dcj = _pairs_same_frame(gt.frame[dc_rows], det.frame)
    dci = dc_rows[dci]

    for cls in config.classes:
        c = cls.lower()
        neigh = NEIGHBOURS.get(c, ())
        valid_class = np.where(gt_type == c, 1, np.where(np.isin(gt_type, neigh), 0, -1))
        det_is_cls = det_type == c
        gt_rows = np.nonzero(valid_class >= 0)[0]
        # Detections that can take part for some difficulty: of the class, or too small (flag 1).
        det_rows = np.nonzero(det_is_cls | (det_height < max_min_height))[0]
        pi, pj = _pairs_same_frame(gt.frame[gt_rows], det.frame[det_rows])
        pi, pj = gt_rows[pi], det_rows[pj]
        for metric in config.metrics:
            ov = pairwise_overlap(_overlap_input(gt, metric, pi), _overlap_input(det, metric, pj), metric)
            ov_dc = pairwise_overlap(_overlap_input(det, metric, dcj), _overlap_input(gt, metric, dci),
                                     metric, mode="a")
            for thr, lab in config.thresholds_for(cls):
                graph = kitti_match.build_graph(pi, pj, ov, thr, len(gt), len(det))
                in_dc = np.zeros(len(det), dtype=bool)
                in_dc[dcj[ov_dc > thr]] = True
                for d, dname in enumerate(DIFFICULTIES):
                    ignore = ((gt.occluded > MAX_OCCLUSION[d]) | (gt.truncated > MAX_TRUNCATION[d])
                              | (gt_height <= MIN_HEIGHT[d]))
                    small = det_height < MIN_HEIGHT[d]
                    for rlab, rng in range_bins:
                        ig = ignore
                        sm = small
                        if rng is not None:
                            ig = ignore | (gt_dist < rng[0]) | (gt_dist >= rng[1])
                            sm = small | (det_is_cls & ((det_dist < rng[0]) | (det_dist >= rng[1])))
                        gt_flag = np.where((valid_class == 1) & ~ig, 0,
                                           np.where((valid_class == 0) | ((valid_class == 1) & ig), 1, -1))
                        det_flag = np.where(sm, 1, np.where(det_is_cls, 0, -1))
                        curve = _curve(graph, gt_flag, det_flag, det_score, gt.alpha, det.alpha, in_dc,
                                       compute_aos and metric == "bbox")
                        result.curves[(cls, metric, lab, dname, rlab)] = curve
    return result


def evaluate_frames(gt: dict[str, list[KittiObject]], pred: dict[str, list[KittiObject]],
                    classes: tuple[str, ...] = ("Car", "Pedestrian"),
                    iou_thresholds: tuple[float, ...] = (0.5, 0.3)) -> KittiEvalResult:
    """KITTI AP of ``pred`` against ``gt`` ({frame id: objects}) on the frames of ``gt``, in sorted
    id order; a frame missing from ``pred`` has no detections."""
    ids = sorted(gt)
    g = LabelSet.from_objects([gt[i] for i in ids], ids)
    d = LabelSet.from_objects([pred.get(i, []) for i in ids], ids)
    return evaluate_kitti(g, d, KittiEvalConfig(classes=tuple(classes), iou_thresholds=tuple(iou_thresholds)))


def range_label(r: tuple[float, float]) -> str:
    """'0-30', '30-50', '50+' style label of a distance bin in metres."""
    lo, hi = r
    return f"{lo:g}+" if not math.isfinite(hi) else f"{lo:g}-{hi:g}"


def _curve(graph, gt_flag, det_flag, det_score, gt_alpha, det_alpha, in_dc, with_aos) -> CurveResult:
    n_gt = int((gt_flag == 0).sum())
    scores = kitti_match.collect_tp_scores(graph, gt_flag, det_flag, det_score)
    thresholds = get_thresholds(scores, n_gt)
    precision = np.zeros(N_SAMPLE_PTS)
    aos = np.zeros(N_SAMPLE_PTS) if with_aos else None
    recall = np.zeros(0)
    if thresholds.size:
        stats = kitti_match.precision_pass(graph, thresholds, gt_flag, det_flag, det_score,
                                           gt_alpha, det_alpha, in_dc)
        # Ground truths with no candidate edge at all are false negatives at every threshold.
        fn = stats.fn + int(((gt_flag == 0) & ~graph.gt_in_graph).sum())
        # FP = flag-0 detections above the threshold, neither assigned nor inside DontCare.
        counted_scores = np.sort(det_score[(det_flag == 0) & ~in_dc])
        above = counted_scores.size - np.searchsorted(counted_scores, thresholds, side="left")
        fp = above - stats.assigned_counted
        tp = stats.tp
        k = thresholds.size
        if k > N_SAMPLE_PTS:  # cannot happen with the devkit's sampling; guard the array size
            raise RuntimeError(f"{k} score thresholds > {N_SAMPLE_PTS}")
        with np.errstate(divide="ignore", invalid="ignore"):
            precision[:k] = tp / (tp + fp).astype(np.float64)
            if aos is not None:
                aos[:k] = stats.similarity / (tp + fp).astype(np.float64)
            recall = tp / (tp + fn).astype(np.float64)
        precision = _suffix_max(precision)
        if aos is not None:
            aos = _suffix_max(aos)
    return CurveResult(precision, aos, thresholds, n_gt, recall)


def _suffix_max(p: np.ndarray) -> np.ndarray:
    """precision[i] = max(precision[i:]) as C++ ``max_element`` does it (a NaN slot stays NaN)."""
    filled = np.where(np.isnan(p), -np.inf, p)
    out = np.maximum.accumulate(filled[::-1])[::-1]
    return np.where(np.isnan(p), np.nan, out)
