"""Markdown tables of the evaluators' results (pure formatting; no maths, no I/O)."""

from __future__ import annotations

from plot_train.eval.ap_result import RECALLS
from plot_train.eval.kitti_ap import KittiEvalResult

_DIFF = ("Easy", "Mod.", "Hard")
_NAMES = {"bev": "AP_BEV", "3d": "AP_3D", "2d": "AP_2D", "aos": "AOS"}


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def paper_table(result: KittiEvalResult, recall: str = "R40", range_label: str | None = None) -> str:
    """The paper's layout (tab1_kitti): one row per class, AP_BEV / AP_3D per IoU, Easy / Mod. / Hard.

    Classes evaluated at different IoU thresholds (``class_iou``) get a table each.
    """
    ap = result.ap_result(range_label)
    metrics = [m for m in ("bev", "3d") if m in ap.metrics]
    groups: dict[tuple, list[str]] = {}
    for cls in ap.classes:
        groups.setdefault(ap.ious[cls], []).append(cls)
    title = f"KITTI AP ({recall}{', range ' + range_label + ' m' if range_label else ''})"
    blocks = []
    for ious, classes in groups.items():
        head = ["Class"] + [f"{_NAMES[m]}@{lab} {d}" for _, lab in ious for m in metrics for d in _DIFF]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for cls in classes:
            row = [cls] + [_fmt(v) for t, _ in ious for m in metrics for v in ap.ap(cls, m, t, recall)]
            lines.append("| " + " | ".join(row) + " |")
        blocks.append("\n".join(lines))
    return f"**{title}**\n\n" + "\n\n".join(blocks)


def full_table(result: KittiEvalResult, range_label: str | None = None) -> str:
    """Every metric, IoU and recall sampling: rows (class, metric, IoU, R40/R11), columns E/M/H."""
    ap = result.ap_result(range_label)
    lines = ["| Class | Metric | IoU | Recall | Easy | Mod. | Hard |", "|---|---|---|---|---|---|---|"]
    for cls in ap.classes:
        for metric in ap.metrics:
            for recall in RECALLS:
                for t, lab in dict.fromkeys(ap.ious[cls]):  # a threshold listed twice is one row, as in the JSON
                    lines.append(f"| {cls} | {_NAMES[metric]} | {lab} | {recall} | "
                                 + " | ".join(_fmt(v) for v in ap.ap(cls, metric, t, recall)) + " |")
    return "\n".join(lines)


def label_accuracy_table(acc_json: dict) -> str:
    """The label-accuracy layout (tab_labelacc): per class and motion split, AP2D / AOE / ASE per bin."""
    out = []
    for cls, motions in acc_json.items():
        bins = list(next(iter(motions.values())).keys())
        head = ["Objects"] + [f"{b} {k}" for b in bins for k in ("AP2D", "AOE", "ASE")]
        lines = [f"**{cls}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for m, by_bin in motions.items():
            row = [m] + [_fmt(by_bin[b][k]) for b in bins for k in ("AP2D", "AOE", "ASE")]
            lines.append("| " + " | ".join(row) + " |")
        out.append("\n".join(lines))
    return "\n\n".join(out)


def tracking_table(track_json: dict) -> str:
    """One row per sequence and OVERALL: IDSW, FRAG, MOTA (%), IDF1 (%), FP, FN, MOTP (m)."""
    lines = ["| Sequence | IDSW | FRAG | MOTA | IDF1 | FP | FN | GT | MOTP (m) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, r in track_json.items():
        lines.append(f"| {name} | {r['IDSW']} | {r['FRAG']} | {_fmt(r['MOTA'])} | {_fmt(r['IDF1'])} | "
                     f"{r['FP']} | {r['FN']} | {r['GT']} | {_fmt(r['MOTP_m'])} |")
    return "\n".join(lines)
