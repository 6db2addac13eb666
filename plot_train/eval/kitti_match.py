"""The KITTI devkit's per-frame greedy matching, vectorised over frames and score thresholds.

Facts reproduced (KITTI object devkit ``evaluate_object.cpp``, ``computeStatistics``; the same in
the Python port ``kitti-object-eval-python/eval.py``, ``compute_statistics_jit``):

* Ground truth is visited in file order; a ground truth flagged -1 (other class) is skipped.
* A detection is a candidate for a ground truth when its overlap is strictly above the
  threshold, it is not flagged -1 and not yet assigned (and, when precision is computed, its
  score is not below the score threshold).
* Collecting scores (``compute_fp = false``): the candidate with the highest score wins
  (first one on ties), whatever its ignore flag.
* Precision pass (``compute_fp = true``): the first candidate with the largest overlap among
  detections flagged 0 wins; only when there is none, the first candidate flagged 1 (too small).
* An assignment to an ignored ground truth (flag 1) or of an ignored detection (flag 1) only
  marks the detection used; otherwise it is a true positive. A valid ground truth (flag 0) with
  no candidate is a false negative.

The greedy order only couples ground truths and detections that share candidate edges, so the
work is split into connected components of the candidate graph (almost all are one ground
truth and one detection) and components of equal shape are processed together as arrays of
shape (components, thresholds, detections), looping only over the few ground-truth slots.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

NO_DETECTION = -10000.0  # devkit: a score must exceed this to be picked while collecting


@dataclass
class Bucket:
    """Components of one shape: G ground truths x D detections each (C components).

    ``overlap`` (C, G, D) is -inf where there is no candidate edge; ``gt`` (C, G) and ``det``
    (C, D) are global indices into the ground-truth / detection arrays, in file order.
    """

    overlap: np.ndarray
    gt: np.ndarray
    det: np.ndarray


@dataclass
class Graph:
    """Candidate edges of one class / metric / IoU threshold, split into component buckets."""

    buckets: list[Bucket]
    gt_in_graph: np.ndarray  # (n_gt_total,) bool: ground truths with at least one edge


def build_graph(gt_idx: np.ndarray, det_idx: np.ndarray, overlap: np.ndarray, threshold: float,
                n_gt: int, n_det: int) -> Graph:
    """Group candidate edges (overlap > threshold) into components of equal shape.

    Args:
        gt_idx, det_idx, overlap: (P,) same-frame pairs and their overlaps.
        threshold: the IoU threshold; an edge needs overlap strictly above it (devkit ``>``).
        n_gt, n_det: sizes of the global arrays.
    """
    keep = overlap > threshold
    gi, dj, ov = gt_idx[keep], det_idx[keep], overlap[keep]
    gt_in = np.zeros(n_gt, dtype=bool)
    gt_in[gi] = True
    if gi.size == 0:
        return Graph([], gt_in)
    ug, gi_c = np.unique(gi, return_inverse=True)
    ud, dj_c = np.unique(dj, return_inverse=True)
    ng, nd = ug.size, ud.size
    adj = coo_matrix((np.ones(gi.size), (gi_c, ng + dj_c)), shape=(ng + nd, ng + nd))
    _, label = connected_components(adj, directed=False)
    g_lab, d_lab = label[:ng], label[ng:]
    # Local slots in file order: ug / ud are sorted global indices, so a stable sort by label
    # keeps file order inside each component.
    g_order = np.argsort(g_lab, kind="stable")
    d_order = np.argsort(d_lab, kind="stable")
    ncomp = label.max() + 1
    g_count = np.bincount(g_lab, minlength=ncomp)
    d_count = np.bincount(d_lab, minlength=ncomp)
    g_start = np.concatenate([[0], np.cumsum(g_count)[:-1]])
    d_start = np.concatenate([[0], np.cumsum(d_count)[:-1]])
    g_slot = np.empty(ng, dtype=np.int64)
    g_slot[g_order] = np.arange(ng) - g_start[g_lab[g_order]]
    d_slot = np.empty(nd, dtype=np.int64)
    d_slot[d_order] = np.arange(nd) - d_start[d_lab[d_order]]

    buckets = []
    shape_key = g_count * 100000 + d_count
    for key in np.unique(shape_key):
        comps = np.nonzero(shape_key == key)[0]
        g_n, d_n = int(g_count[comps[0]]), int(d_count[comps[0]])
        pos = np.full(ncomp, -1, dtype=np.int64)
        pos[comps] = np.arange(comps.size)
        gt_arr = np.empty((comps.size, g_n), dtype=np.int64)
        sel = pos[g_lab] >= 0
        gt_arr[pos[g_lab[sel]], g_slot[sel]] = ug[sel]
        det_arr = np.empty((comps.size, d_n), dtype=np.int64)
        sel = pos[d_lab] >= 0
        det_arr[pos[d_lab[sel]], d_slot[sel]] = ud[sel]
        ov_arr = np.full((comps.size, g_n, d_n), -np.inf)
        e_comp = g_lab[gi_c]
        sel = pos[e_comp] >= 0
        ov_arr[pos[e_comp[sel]], g_slot[gi_c[sel]], d_slot[dj_c[sel]]] = ov[sel]
        buckets.append(Bucket(ov_arr, gt_arr, det_arr))
    return Graph(buckets, gt_in)


def collect_tp_scores(graph: Graph, gt_flag: np.ndarray, det_flag: np.ndarray,
                      det_score: np.ndarray) -> np.ndarray:
    """Scores of the true positives found with no score threshold (devkit ``compute_fp=false``).

    Args:
        gt_flag: (n_gt,) devkit ignore flags 0 / 1 / -1. det_flag: (n_det,) the same.
        det_score: (n_det,) detection scores.
    Returns:
        (K,) scores, one per true positive.
    """
    out = []
    for b in graph.buckets:
        c, g_n, d_n = b.overlap.shape
        dflag = det_flag[b.det]
        dscore = det_score[b.det]
        usable = (dflag != -1) & (dscore > NO_DETECTION)
        assigned = np.zeros((c, d_n), dtype=bool)
        rows = np.arange(c)
        for g in range(g_n):
            gflag = gt_flag[b.gt[:, g]]
            cand = np.isfinite(b.overlap[:, g, :]) & usable & ~assigned
            has = cand.any(1) & (gflag != -1)
            if not has.any():
                continue
            pick = np.argmax(np.where(cand, dscore, -np.inf), axis=1)
            assigned[rows[has], pick[has]] = True
            tp = has & (gflag == 0) & (dflag[rows, pick] == 0)
            out.append(dscore[rows[tp], pick[tp]])
    return np.concatenate(out) if out else np.zeros(0)


@dataclass
class PassStats:
    """Per-threshold counts of the components (shape (T,) each)."""

    tp: np.ndarray
    fn: np.ndarray
    similarity: np.ndarray  # sum over true positives of (1 + cos(alpha_gt - alpha_det)) / 2
    assigned_counted: np.ndarray  # assigned detections flagged 0 and outside DontCare


def precision_pass(graph: Graph, thresholds: np.ndarray, gt_flag: np.ndarray, det_flag: np.ndarray,
                   det_score: np.ndarray, gt_alpha: np.ndarray, det_alpha: np.ndarray,
                   det_in_dc: np.ndarray) -> PassStats:
    """Matching at every score threshold (devkit ``compute_fp=true``), components only."""
    t_n = thresholds.size
    tp = np.zeros(t_n, dtype=np.int64)
    fn = np.zeros(t_n, dtype=np.int64)
    sim = np.zeros(t_n)
    counted = np.zeros(t_n, dtype=np.int64)
    thr = thresholds[None, :, None]
    for b in graph.buckets:
        c, g_n, d_n = b.overlap.shape
        dflag = det_flag[b.det][:, None, :]
        base = (dflag != -1) & (det_score[b.det][:, None, :] >= thr)  # (C, T, D)
        f0 = dflag == 0
        f1 = dflag == 1
        assigned = np.zeros((c, t_n, d_n), dtype=bool)
        dal = det_alpha[b.det]
        for g in range(g_n):
            gflag = gt_flag[b.gt[:, g]][:, None]  # (C, 1)
            ov = b.overlap[:, g, None, :]  # (C, 1, D)
            cand = np.isfinite(ov) & base & ~assigned
            c0 = cand & f0
            c1 = cand & f1
            has0 = c0.any(-1)
            has = has0 | c1.any(-1)
            fn += (~has & (gflag == 0)).sum(0)
            active = has & (gflag != -1)
            if not active.any():
                continue
            pick = np.where(has0, np.argmax(np.where(c0, ov, -np.inf), axis=-1), np.argmax(c1, axis=-1))
            ci, ti = np.nonzero(active)
            assigned[ci, ti, pick[ci, ti]] = True
            is_tp = active & (gflag == 0) & has0
            ci, ti = np.nonzero(is_tp)
            tp += np.bincount(ti, minlength=t_n)
            delta = gt_alpha[b.gt[ci, g]] - dal[ci, pick[ci, ti]]
            sim += np.bincount(ti, weights=(1.0 + np.cos(delta)) / 2.0, minlength=t_n)
        keep = assigned & f0 & ~det_in_dc[b.det][:, None, :]
        counted += keep.sum((0, 2))
    return PassStats(tp, fn, sim, counted)
