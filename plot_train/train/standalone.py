"""Raw PLOT labels used as a detector vs the detector trained on them, on the same frames.

The paper's Tab. 5 (top rows: Train x / Train v, AP_3D and AP_BEV at IoU 0.3) and its figure
``fig:raw_trained_qual`` (BEV: ground truth, raw labels, predictions). Pure functions here; the
command (``plot-train standalone``) and the demo call them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plot_train.data.kitti.labels import read_label_file
from plot_train.data.kitti.objects import KittiObject

PAPER_TAB5_KITTI = {  # the paper's Tab. 5, KITTI rows (Car, R40): AP_3D@0.3 E/M/H, AP_BEV@0.3 E/M/H
    "raw PLOT labels": ([59.82, 51.00, 45.40], [62.41, 54.18, 48.44]),
    "MonoDETR trained on them": ([80.48, 60.83, 51.49], [83.06, 63.59, 54.15]),
}


def read_ground_truth(root: str | Path, ids: list[str]) -> dict[str, list[KittiObject]]:
    """``root/label_2/<id>.txt`` for each id (KITTI object layout)."""
    return {fid: read_label_file(Path(root) / "label_2" / f"{fid}.txt") for fid in ids}


@dataclass
class StandaloneRow:
    """One row of the comparison: ``name``, whether a detector was trained, and its AP JSON
    (:meth:`plot_train.eval.ap_result.APResult.to_json`): ``mean`` over seeds (or the one run),
    ``std`` over seeds in the same shape (None: one run, no spread)."""

    name: str
    trained: bool
    mean: dict
    std: dict | None = None


def standalone_table(rows: list[StandaloneRow], cls: str = "Car", iou: str = "0.3", with_paper: bool = True) -> str:
    """Tab. 5 (top) layout: Train | AP_3D@iou E/M/H | AP_BEV@iou E/M/H (R40, %), each cell
    ``mean ± std`` over seeds (the mean alone for one run), plus the paper's rows."""
    from plot_train.eval.ap_result import APResult
    from plot_train.eval.seed_stats import mean_std_cells

    head = ["", "Train"] + [f"AP_3D@{iou} {d}" for d in ("Easy", "Mod.", "Hard")] + \
        [f"AP_BEV@{iou} {d}" for d in ("Easy", "Mod.", "Hard")]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        mean = APResult.from_json(r.mean, f"{r.name}: mean AP")
        std = None if r.std is None else APResult.from_json(r.std, f"{r.name}: std AP")
        cells = []
        for metric in ("3d", "bev"):
            m = mean.ap(cls, metric, float(iou), "R40")
            cells += mean_std_cells(m, None if std is None else std.ap(cls, metric, float(iou), "R40"))
        lines.append(f"| {r.name} ({cls}) | {'yes' if r.trained else 'no'} | " + " | ".join(cells) + " |")
    if with_paper and cls == "Car" and iou == "0.3":
        for name, (ap3d, apbev) in PAPER_TAB5_KITTI.items():
            trained = "yes" if "trained" in name else "no"
            lines.append(f"| paper, KITTI: {name} | {trained} | " + " | ".join(f"{v:.2f}" for v in ap3d + apbev) + " |")
    return "\n".join(lines)


def depth_errors(gt: dict[str, list[KittiObject]], dets: dict[str, list[KittiObject]], cls: str = "Car",
                 min_iou: float = 0.5) -> dict[str, float | int]:
    """Depth bias and MAE (metres, rect z of the box, detection - ground truth) of the ground-truth
    ``cls`` objects found in 2D: each one's detection of the same class with the highest 2D IoU,
    if >= ``min_iou`` (a detection may serve several objects; this measures depth, not recall).
    Returns ``n_gt``, ``n`` (found), ``bias`` and ``mae`` (None when none is found)."""
    from plot_train.geometry.iou import iou_2d

    errs = []
    n_gt = 0
    for fid, objs in gt.items():
        cands = [d for d in dets.get(fid, []) if d.type == cls]
        for o in objs:
            if o.type != cls:
                continue
            n_gt += 1
            if not cands:
                continue
            ious = iou_2d([o.bbox], [d.bbox for d in cands])[0]
            if ious.max() >= min_iou:
                errs.append(cands[int(np.argmax(ious))].location[2] - o.location[2])
    e = np.asarray(errs, dtype=float)
    return {"n_gt": n_gt, "n": int(e.size), "bias": float(e.mean()) if e.size else None,
            "mae": float(np.abs(e).mean()) if e.size else None}


def depth_table(rows: dict[str, dict], cls: str = "Car") -> str:
    """Markdown: one row per name of :func:`depth_errors` results (found / ground truth, bias, MAE)."""
    lines = [f"| depth of the {cls} objects found in 2D (IoU >= 0.5) | found / ground truth | bias (m) | MAE (m) |",
             "|---|---|---|---|"]
    for name, r in rows.items():
        bias = "-" if r["bias"] is None else f"{r['bias']:+.2f}"
        mae = "-" if r["mae"] is None else f"{r['mae']:.2f}"
        lines.append(f"| {name} | {r['n']} / {r['n_gt']} | {bias} | {mae} |")
    return "\n".join(lines)


def beats_raw(numbers: dict, cls: str = "Car", iou: str = "0.5") -> dict:
    """Does the trained detector beat the raw labels at AP_3D@``iou`` Moderate (R40)? From the
    JSON of :func:`plot_train.train.experiment.run_standalone` (``raw_full`` / ``trained_full``,
    the evaluate command's layout). Returns ``raw``, ``trained`` (%, None when missing) and
    ``beats`` (True only when both exist and trained > raw)."""
    def moderate(full):
        try:
            return full[cls]["3d"]["R40"][iou][1]
        except (KeyError, IndexError, TypeError):
            return None

    raw, trained = moderate(numbers.get("raw_full")), moderate(numbers.get("trained_full"))
    return {"raw": raw, "trained": trained, "beats": raw is not None and trained is not None and trained > raw}


def _bev_boxes(ax, objs: list[KittiObject], color: str, style: str, label: str, classes: tuple[str, ...]) -> None:
    from plot_train.geometry.boxes import bev_corners

    first = True
    for o in objs:
        if o.type not in classes:
            continue
        c = bev_corners(o.location[None], o.dims[None], np.array([o.ry]))[0]
        c = np.vstack([c, c[:1]])
        ax.plot(c[:, 0], c[:, 1], style, color=color, lw=1.4, label=label if first else None)
        first = False


def bev_figure(path: str | Path, frames: list[str], gt: dict, raw: dict, pred: dict,
               classes: tuple[str, ...] = ("Car", "Pedestrian", "Cyclist"), max_depth: float = 60.0) -> Path:
    """BEV panels (x right, z forward, metres): ground truth (black), raw PLOT labels (orange),
    trained detector (blue) for each of ``frames``; written atomically as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from plot_train.data.atomic import atomic_write_bytes

    n = len(frames)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 4.6), squeeze=False)
    for ax, fid in zip(axes[0], frames):
        _bev_boxes(ax, gt.get(fid, []), "black", "-", "ground truth", classes)
        _bev_boxes(ax, raw.get(fid, []), "tab:orange", "--", "raw PLOT labels", classes)
        _bev_boxes(ax, pred.get(fid, []), "tab:blue", "-", "trained detector", classes)
        ax.plot([0, -max_depth * 0.6], [0, max_depth], color="0.7", lw=0.8)
        ax.plot([0, max_depth * 0.6], [0, max_depth], color="0.7", lw=0.8)
        ax.plot(0, 0, "k^")
        ax.set_xlim(-25, 25)
        ax.set_ylim(-2, max_depth)
        ax.set_aspect("equal")
        ax.set_title(f"frame {fid}", fontsize=9)
        ax.set_xlabel("x (m)")
    axes[0][0].set_ylabel("z (m)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    for ax in axes[0][1:]:
        h, lab = ax.get_legend_handles_labels()
        for hh, ll in zip(h, lab):
            if ll not in labels:
                handles.append(hh)
                labels.append(ll)
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def pick_frames(gt: dict[str, list[KittiObject]], n: int = 4, cls: str = "Car") -> list[str]:
    """The ``n`` frames with the most ground-truth objects of ``cls`` (ties by name), for figures."""
    ranked = sorted(gt, key=lambda f: (-sum(o.type == cls for o in gt[f]), f))
    return sorted(ranked[:n])
