"""Markdown tables of the evaluators' results (pure formatting; no maths, no I/O)."""

from __future__ import annotations

from plot_train.eval.kitti_ap import KittiEvalResult

_DIFF = ("Easy", "Mod.", "Hard")
_NAMES = {"bev": "AP_BEV", "3d": "AP_3D", "bbox": "AP_2D", "aos": "AOS"}


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def paper_table(result: KittiEvalResult, recall: str = "R40", range_label: str | None = None) -> str:
    """The paper's layout (tab1_kitti): one row per class, AP_BEV / AP_3D per IoU, Easy / Mod. / Hard.

    Classes evaluated at different IoU thresholds (``class_iou``) get a table each.
    """
    js = result.to_json(range_label)
    metrics = [m for m in ("bev", "3d") if m in result.config.metrics]
    groups: dict[tuple, list[str]] = {}
    for cls in js:
        groups.setdefault(tuple(lab for _, lab in result.config.thresholds_for(cls)), []).append(cls)
    title = f"KITTI AP ({recall}{', range ' + range_label + ' m' if range_label else ''})"
    blocks = []
    for labs, classes in groups.items():
        head = ["Class"] + [f"{_NAMES[m]}@{lab} {d}" for lab in labs for m in metrics for d in _DIFF]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for cls in classes:
            row = [cls] + [_fmt(v) for lab in labs for m in metrics for v in js[cls][m][recall][lab]]
            lines.append("| " + " | ".join(row) + " |")
        blocks.append("\n".join(lines))
    return f"**{title}**\n\n" + "\n\n".join(blocks)


def full_table(result: KittiEvalResult, range_label: str | None = None) -> str:
    """Every metric, IoU and recall sampling: rows (class, metric, IoU, R40/R11), columns E/M/H."""
    js = result.to_json(range_label)
    lines = ["| Class | Metric | IoU | Recall | Easy | Mod. | Hard |", "|---|---|---|---|---|---|---|"]
    for cls, entry in js.items():
        for metric, by_recall in entry.items():
            for recall in ("R40", "R11"):
                for lab, vals in by_recall[recall].items():
                    lines.append(f"| {cls} | {_NAMES[metric]} | {lab} | {recall} | "
                                 + " | ".join(_fmt(v) for v in vals) + " |")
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
