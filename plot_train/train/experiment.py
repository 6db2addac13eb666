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
from plot_train.eval.error_analysis import oracle_table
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
)


def label_split(cfg: TrainConfig, split: str, progress: bool | None = None):
    """The PLOT label source of ``split`` with every window labeled now; returns (source, counts).
    ``progress``: a bar over the windows (None: on a terminal only)."""
    from plot_train.train.console import show_bar

    source = build_label_source(cfg, cfg.data.root, split, pseudo=cfg.pseudo.to_dict())
    counts = source.prefetch(progress=show_bar(progress))
    return source, counts


def seed_json(raw: dict, rounds: list[dict], seeds: list[int], **extra) -> dict:
    """The ``--json`` layout of ``standalone`` and ``selftrain``: ``{"raw": AP, "trained": summary of
    the last round, "rounds": [{"labels": AP or summary, "trained": summary, ...}], "seeds": [...],
    "std": "sample (n - 1)", **extra}``; a summary is ``{"mean", "std", "per_seed"}``
    (:func:`plot_train.eval.seed_stats.seed_summary`), AP the evaluate command's JSON."""
    from plot_train.eval.seed_stats import STD_KIND

    return {"raw": raw, "trained": rounds[-1]["trained"], "rounds": rounds, "seeds": seeds, "std": STD_KIND, **extra}


JSON_NOTES = {
    "raw": "the raw PLOT labels of the validation keyframes, scored as a detector against their ground truth",
    "trained": "the detector of the last round, on the same validation frames (last epoch's weights)",
    "rounds.labels": "the labels that round trained on, scored against the ground truth of the training keyframes",
    "seeds": "seed i seeds the detector's initialisation, data order and augmentation; the labels are made once",
    "error_analysis_car": "Car AP of the raw labels and the first seed's detector with one attribute of every box "
                          "matched at 2D IoU >= 0.5 taken from the ground truth (plot_train/eval/error_analysis.py)",
}


def run_standalone(cfg: TrainConfig, out: Path, *, ckpt: str | Path | None = None,
                   classes: tuple[str, ...] | None = None, report: Report | None = None, seeds: int = 1,
                   json_path: str | Path | None = None) -> dict:
    """Raw PLOT labels vs the detector trained on them with ``seeds`` seeds
    (:mod:`plot_train.train.seeds`; runs in OUT/seed_<s>/round_0, resumable and shared with
    ``selftrain``) on the validation
    frames; writes OUT/standalone.{md,json} (the :func:`seed_json` layout; also to ``json_path``)
    and OUT/standalone_bev.png (the first seed's boxes), and returns the table and numbers."""
    from plot_train.eval.seed_stats import seed_summary
    from plot_train.train.seeds import ValFrames, predictions_of, seed_values

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if ckpt is not None and seeds != 1:
        raise ValueError(f"--ckpt scores one trained detector; --seeds {seeds} trains {seeds} (give one of them)")
    classes = tuple(classes or [c for c in cfg.data.classes if c in ("Car", "Pedestrian", "Cyclist")])
    own_report = report is None
    report = report or Report("plot-train standalone", out, config=cfg.to_dict())
    train_source, val_source = _label_both(cfg, report)
    val_ids = sorted(val_source.specs)
    raw = {fid: val_source(fid) for fid in val_ids}
    val = ValFrames(val_ids, read_ground_truth(cfg.data.root, val_ids), classes,
                    tuple(float(v) for v in cfg.eval.iou_thresholds))
    t0 = time.perf_counter()
    runs = [_checkpoint_run(ckpt, cfg, val)] if ckpt is not None else \
        [_seed_run(cfg, s, out, train_source, val) for s in seed_values(cfg.seed, seeds)]
    report.time(f"detector training + prediction ({len(runs)} seed{'s' * (len(runs) > 1)})", time.perf_counter() - t0)

    raw_js = evaluate_frames(val.ground_truth, raw, classes, val.ious).to_json()
    trained = seed_summary([r["val"] for r in runs])
    train_ids = sorted(train_source.specs)
    labels_js = evaluate_frames(read_ground_truth(cfg.data.root, train_ids), {f: train_source(f) for f in train_ids},
                                classes, val.ious).to_json()
    numbers = seed_json(raw_js, [{"round": 0, "labels": labels_js, "trained": trained}],
                        [r["seed"] for r in runs], notes=JSON_NOTES, val_frames=len(val_ids),
                        train_frames=len(train_ids), checkpoints=[r["checkpoint"] for r in runs])
    rows = [StandaloneRow("raw PLOT labels", False, raw_js),
            StandaloneRow(f"detector trained on PLOT ({len(runs)} seed{'s' * (len(runs) > 1)})", True,
                          trained["mean"], trained["std"])]
    table = "\n\n".join(standalone_table(rows, cls=c, iou=str(val.ious[-1]), with_paper=(c == "Car")) for c in classes)
    gt = val.ground_truth
    depth = {"raw PLOT labels": depth_errors(gt, raw),
             "detector trained on PLOT (first seed)": depth_errors(gt, predictions_of(runs[0]))}
    table += "\n\n" + depth_table(depth)
    numbers["depth_car"] = {"raw": depth["raw PLOT labels"], "trained": depth["detector trained on PLOT (first seed)"]}
    if "Car" in classes:  # where the Car boxes lose AP (the verdict's class)
        oracle = _error_analysis(cfg.data.root, gt, raw, predictions_of(runs[0]), val.ious)
        table += "\n\n" + oracle_table({"raw PLOT labels": oracle["raw"], "detector (first seed)": oracle["trained"]},
                                       ious=tuple(str(i) for i in val.ious))
        numbers["error_analysis_car"] = oracle
    if json_path is not None:
        atomic_write_json(json_path, numbers)
    atomic_write_json(out / "standalone.json", numbers)
    atomic_write_text(out / "standalone.md", table + "\n")
    fig = bev_figure(out / "standalone_bev.png", pick_frames(gt, 4), gt, raw, predictions_of(runs[0]))
    report.add(f"Standalone comparison ({len(val_ids)} validation frames, R40, %; mean ± sample std over "
               f"seeds {numbers['seeds']})", table)
    report.add_image("BEV: ground truth (black), raw PLOT labels (orange), trained detector (blue, first seed)", fig)
    if own_report:
        report.write()
    # raw_full / trained_full: the first seed's AP JSON, as before seeds (the ablation tables read them)
    compat = {"raw_full": raw_js, "trained_full": runs[0]["val"], "checkpoint": runs[0]["checkpoint"]}
    return {"table": table, "numbers": {**numbers, **compat}, "figure": fig, "checkpoint": runs[0]["checkpoint"]}


def _error_analysis(root, gt: dict, raw: dict, predicted: dict, ious) -> dict:
    """Car AP JSON of the raw labels and the predictions with one attribute of each matched box
    from the ground truth (:mod:`plot_train.eval.error_analysis`), rays from each frame's camera 2."""
    from plot_train.eval.error_analysis import camera_centres, oracle_ap

    cams = camera_centres(Path(root) / "calib", gt)
    return {name: oracle_ap(gt, boxes, cams, classes=("Car",), iou_thresholds=tuple(ious))
            for name, boxes in (("raw", raw), ("trained", predicted))}


def _label_both(cfg: TrainConfig, report: Report):
    """PLOT labels of the training and validation splits (made now or read from the cache)."""
    from plot_train.report import markdown_table

    t0 = time.perf_counter()
    train_source, train_counts = label_split(cfg, cfg.data.train_split)
    val_source, val_counts = label_split(cfg, cfg.data.val_split)
    report.time("PLOT labeling (train + val windows)", time.perf_counter() - t0)
    report.add("PLOT labeling", markdown_table(["split", *train_counts.keys()],
                                                [[cfg.data.train_split, *train_counts.values()],
                                                 [cfg.data.val_split, *val_counts.values()]]))
    return train_source, val_source


def _seed_run(cfg: TrainConfig, seed: int, out: Path, labels, val) -> dict:
    """One seed of the standalone comparison: round 0 of self-training, in the same folder
    (OUT/seed_<s>/round_0) under the same key, resumable (:func:`plot_train.train.seeds.train_scored`)."""
    import dataclasses

    from plot_train.train.seeds import round_dir, round_key, train_scored

    scfg = dataclasses.replace(cfg, seed=seed)
    return train_scored(scfg, round_dir(out, seed, 0), round_key(0, scfg.to_dict()), labels=labels, val=val)


def _checkpoint_run(ckpt: str | Path, cfg: TrainConfig, val) -> dict:
    """The standalone comparison's detector given as a checkpoint (``--ckpt``): scored, not trained."""
    from plot_train.train import runner
    from plot_train.train.seeds import scored_as_written

    lines, pred = scored_as_written(runner.predict(runner.load_module(ckpt), cfg, val.ids))
    return {"seed": None, "checkpoint": str(ckpt),
            "val": evaluate_frames(val.ground_truth, pred, val.classes, val.ious).to_json(), "predictions": lines}
