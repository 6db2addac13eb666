"""Temporal consistency of labelled tracks: ID switches, fragmentations, MOTA, IDF1 (motmetrics).

Ground truth and labels are matched per frame by BEV centre distance in the camera frame,
sqrt(dx^2 + dz^2) in metres, with a gate (default 2 m; pairs farther apart cannot match), through
``motmetrics`` (CLEAR-MOT and identity metrics; Milan et al. 2016, Ristani et al. 2016), not by
hand. DontCare rows (track id -1) are dropped on both sides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TrackLabels = dict  # {frame: [(track_id, KittiObject), ...]} as read by read_tracking_labels


@dataclass
class TrackingResult:
    """Summary of one sequence (or the overall row): counts and rates as motmetrics defines them."""

    num_frames: int
    num_objects: int
    num_switches: int
    num_fragmentations: int
    num_false_positives: int
    num_misses: int
    mota: float  # fraction (1 - (FN + FP + IDSW) / GT); may be negative
    motp: float  # mean BEV centre distance of matches, metres
    idf1: float  # fraction
    mostly_tracked: int
    mostly_lost: int


_METRICS = ("num_frames", "num_objects", "num_switches", "num_fragmentations", "num_false_positives",
            "num_misses", "mota", "motp", "idf1", "mostly_tracked", "mostly_lost")


def _frame_items(labels: TrackLabels, frame: int, classes: set[str]) -> tuple[list[int], np.ndarray]:
    ids, xz = [], []
    for tid, obj in labels.get(frame, []):
        if tid < 0 or obj.type.lower() not in classes:
            continue
        ids.append(int(tid))
        xz.append((obj.location[0], obj.location[2]))
    return ids, np.asarray(xz, dtype=np.float64).reshape(-1, 2)


def accumulate_sequence(gt: TrackLabels, pred: TrackLabels, classes: tuple[str, ...] = ("Car",),
                        max_distance: float = 2.0):
    """A ``motmetrics.MOTAccumulator`` of one sequence.

    Args:
        gt, pred: ``{frame: [(track_id, KittiObject)]}``; frames missing on one side are empty.
        classes: evaluated classes (case-insensitive; a label of another class is left out).
        max_distance: gate in metres on the BEV centre distance.
    """
    import motmetrics as mm

    cls = {c.lower() for c in classes}
    acc = mm.MOTAccumulator(auto_id=False)
    frames = sorted(set(gt) | set(pred))
    if frames:
        frames = list(range(min(frames), max(frames) + 1))
    for f in frames:
        gid, gxz = _frame_items(gt, f, cls)
        pid, pxz = _frame_items(pred, f, cls)
        d = np.sqrt(((gxz[:, None, :] - pxz[None, :, :]) ** 2).sum(-1)) if gid and pid else \
            np.zeros((len(gid), len(pid)))
        d = np.where(d < max_distance, d, np.nan)
        acc.update(gid, pid, d, frameid=f)
    return acc


def evaluate_tracking(sequences: dict[str, tuple[TrackLabels, TrackLabels]],
                      classes: tuple[str, ...] = ("Car",), max_distance: float = 2.0) -> dict[str, TrackingResult]:
    """Tracking metrics per sequence and ``"OVERALL"``.

    Args:
        sequences: ``{name: (gt, pred)}`` track labels per sequence.
    Returns:
        ``{name: TrackingResult}`` with an extra ``"OVERALL"`` entry (motmetrics' pooled summary).
    """
    import motmetrics as mm

    names = list(sequences)
    accs = [accumulate_sequence(*sequences[n], classes=classes, max_distance=max_distance) for n in names]
    mh = mm.metrics.create()
    summary = mh.compute_many(accs, metrics=list(_METRICS), names=names, generate_overall=True)
    out = {}
    for name, row in summary.iterrows():
        vals = {k: row[k] for k in _METRICS}
        for k in _METRICS:
            if k in ("mota", "motp", "idf1"):
                vals[k] = float(vals[k]) if np.isfinite(vals[k]) else float("nan")
            else:
                vals[k] = int(vals[k])
        out["OVERALL" if name == "OVERALL" else str(name)] = TrackingResult(**vals)
    return out


def tracking_to_json(results: dict[str, TrackingResult]) -> dict:
    """Plain-JSON form; MOTA / IDF1 in percent, MOTP in metres."""
    out = {}
    for name, r in results.items():
        out[name] = {
            "IDSW": r.num_switches, "FRAG": r.num_fragmentations, "FP": r.num_false_positives,
            "FN": r.num_misses, "GT": r.num_objects, "MT": r.mostly_tracked, "ML": r.mostly_lost,
            "MOTA": _pct(r.mota), "IDF1": _pct(r.idf1),
            "MOTP_m": None if not np.isfinite(r.motp) else round(r.motp, 4),
        }
    return out


def _pct(v: float) -> float | None:
    return None if not np.isfinite(v) else round(100.0 * v, 4)
