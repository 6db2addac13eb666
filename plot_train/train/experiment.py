"""Whole experiments on PLOT labels: label -> train -> compare, as functions of a config.

``run_standalone`` is the paper's standalone comparison (Tab. 5, top): it labels the training
and validation keyframes with PLOT (cached), trains the detector on the training labels unless a
checkpoint is given, and evaluates both the raw validation labels and the detector's predictions
against the ground truth of the same frames.
"""

from __future__ import annotations

import time
from pathlib import Path

from plot_train.data.atomic import atomic_write_json, atomic_write_text
from plot_train.eval.kitti_ap import evaluate_frames
from plot_train.pseudo.source import build_label_source
from plot_train.report import Report
from plot_train.train.config import TrainConfig
from plot_train.train.standalone import (
    StandaloneRow,
    bev_figure,
    depth_errors,
    depth_table,
    pick_frames,
    read_ground_truth,
    standalone_table,
    summary_numbers,
)


def label_split(cfg: TrainConfig, split: str, progress: bool | None = None):
    """The PLOT label source of ``split`` with every window labeled now; returns (source, counts).
    ``progress``: a bar over the windows (None: on a terminal only)."""
    from plot_train.train.console import show_bar

    source = build_label_source(cfg, cfg.data.root, split, pseudo=cfg.pseudo.to_dict())
    counts = source.prefetch(progress=show_bar(progress))
    return source, counts


def run_standalone(cfg: TrainConfig, out: Path, *, ckpt: str | Path | None = None,
                   classes: tuple[str, ...] | None = None, report: Report | None = None) -> dict:
    """Raw PLOT labels vs the trained detector on the validation frames; writes OUT/standalone.{md,json}
    and OUT/standalone_bev.png, and returns the table and numbers."""
    from plot_train.report import markdown_table
    from plot_train.train.runner import fit, load_module, predict

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    classes = tuple(classes or [c for c in cfg.data.classes if c in ("Car", "Pedestrian", "Cyclist")])
    own_report = report is None
    report = report or Report("plot-train standalone", out, config=cfg.to_dict())

    t0 = time.perf_counter()
    train_source, train_counts = label_split(cfg, cfg.data.train_split)
    val_source, val_counts = label_split(cfg, cfg.data.val_split)
    report.time("PLOT labeling (train + val windows)", time.perf_counter() - t0)
    report.add("PLOT labeling", markdown_table(["split", *train_counts.keys()],
                                                [[cfg.data.train_split, *train_counts.values()],
                                                 [cfg.data.val_split, *val_counts.values()]]))
    val_ids = sorted(val_source.specs)
    raw = {fid: val_source(fid) for fid in val_ids}
    gt = read_ground_truth(cfg.data.root, val_ids)

    t0 = time.perf_counter()
    if ckpt is None:
        trained = fit(cfg, out / "train", train_label_source=train_source)
        ckpt = trained.last_checkpoint
        module = load_module(ckpt) if ckpt is not None else trained.module
        report.time("detector training", time.perf_counter() - t0)
    else:
        module = load_module(ckpt)
    t0 = time.perf_counter()
    pred = predict(module, cfg, val_ids)
    report.time("detector prediction (val)", time.perf_counter() - t0)

    ious = tuple(float(v) for v in cfg.eval.iou_thresholds)
    raw_res = evaluate_frames(gt, raw, classes, ious)
    pred_res = evaluate_frames(gt, pred, classes, ious)
    rows = [StandaloneRow("raw PLOT labels", False, raw_res), StandaloneRow("detector trained on PLOT", True, pred_res)]
    tables = [standalone_table(rows, cls=c, iou=str(ious[-1]), with_paper=(c == "Car")) for c in classes]
    table = "\n\n".join(tables)
    depth = {"raw PLOT labels": depth_errors(gt, raw), "detector trained on PLOT": depth_errors(gt, pred)}
    table += "\n\n" + depth_table(depth)
    fig = bev_figure(out / "standalone_bev.png", pick_frames(gt, 4), gt, raw, pred)
    numbers = {"raw": {c: summary_numbers(raw_res, c, str(ious[-1])) for c in classes},
               "trained": {c: summary_numbers(pred_res, c, str(ious[-1])) for c in classes},
               "raw_full": raw_res.to_json(), "trained_full": pred_res.to_json(),
               "checkpoint": str(ckpt) if ckpt else None, "val_frames": len(val_ids),
               "depth_car": {"raw": depth["raw PLOT labels"], "trained": depth["detector trained on PLOT"]}}
    atomic_write_json(out / "standalone.json", numbers)
    atomic_write_text(out / "standalone.md", table + "\n")
    report.add(f"Standalone comparison ({len(val_ids)} validation frames, R40, %)", table)
    report.add_image("BEV: ground truth (black), raw PLOT labels (orange), trained detector (blue)", fig)
    if own_report:
        report.write()
    return {"table": table, "numbers": numbers, "figure": fig, "checkpoint": ckpt}
