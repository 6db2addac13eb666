"""``plot-train evaluate``: KITTI AP, label accuracy (--labels) and tracking consistency (--tracking).

    plot-train evaluate --gt DIR --pred DIR [--split FILE] [--classes Car Pedestrian]
                        [--iou 0.5 0.3] [--ranges [0-30 30-50 50+]] [--json OUT]
                        [--error-analysis [--calib DIR]]
    plot-train evaluate --labels --gt DIR --pred DIR [--bins 0-20 20-40 40+] [--gt-moving FILE]
    plot-train evaluate --labels --format tracking --gt DIR --pred DIR [--poses DIR]
    plot-train evaluate --tracking --gt DIR --pred DIR [--max-distance 2]

KITTI mode reads ``label_2`` folders, files matched by name (a missing prediction file means no
detections), prints the paper's table and the full one, and writes JSON
``{class: {"3d"|"bev"|"bbox"|"aos": {"R40"|"R11": {iou: [easy, moderate, hard]}}}}`` in percent
with IoU keys as typed. ``--ranges`` writes the same shape per distance bin to
``OUT`` with ``.ranges.json`` in place of ``.json``: ``{bin: {class: ...}}``. ``--error-analysis``
scores the predictions again with one attribute of each box matched at 2D IoU >= 0.5 taken from
the ground truth (:mod:`plot_train.eval.error_analysis`) and writes ``{substitution: {class: ...}}``
to ``OUT`` with ``.error_analysis.json``; the rays start at camera 2's centre from ``--calib``
(default: the ``calib`` folder beside ``--gt``).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``plot-train evaluate`` (no heavy imports here)."""
    parser.add_argument("--gt", required=True, help="ground-truth folder (label_2, or label_02 for tracking)")
    parser.add_argument("--pred", required=True, help="prediction folder, same layout as --gt")
    parser.add_argument("--split", default=None, help="file with one frame name per line (default: every gt file)")
    parser.add_argument("--classes", nargs="+", default=["Car", "Pedestrian"])
    parser.add_argument("--iou", nargs="+", default=["0.5", "0.3"],
                        help="IoU thresholds, the same for 2D/BEV/3D (JSON keys as typed)")
    parser.add_argument("--class-iou", nargs="+", default=None, metavar="CLASS:IOU[,IOU]",
                        help="per-class IoU thresholds overriding --iou, e.g. Car:0.7 Pedestrian:0.5 "
                             "(the official set)")
    parser.add_argument("--ranges", nargs="*", default=None, metavar="BIN",
                        help="range breakdown by GT / detection BEV distance; bins like 0-30 30-50 50+ "
                             "(no value: those three)")
    parser.add_argument("--json", default=None, metavar="OUT", help="write the results as JSON here")
    parser.add_argument("--error-analysis", action="store_true",
                        help="AP again with each matched box's depth / location / size / heading from the ground "
                             "truth (MonoDLE-style oracle): which attribute limits AP")
    parser.add_argument("--calib", default=None,
                        help="--error-analysis: KITTI calib folder (default: GT/../calib; without one the rays "
                             "start at the rectified origin)")
    parser.add_argument("--default-score", type=float, default=None,
                        help="score for prediction lines without a 16th column (else an error)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--labels", action="store_true", help="label accuracy (AP2D / AOE / ASE), nuScenes-style")
    mode.add_argument("--tracking", action="store_true", help="ID switches, fragmentations, MOTA, IDF1")
    parser.add_argument("--format", choices=("object", "tracking"), default="object",
                        help="--labels input: label_2 folders (object) or label_02 sequence files (tracking)")
    parser.add_argument("--bins", nargs="+", default=["0-20", "20-40", "40+"], help="--labels distance bins (m)")
    parser.add_argument("--gt-moving", default=None,
                        help="--labels, object format: JSON {frame: [bool per gt line]} of moving objects")
    parser.add_argument("--poses", default=None,
                        help="--labels, tracking format: folder of SSSS.txt poses (cam_t -> cam_0) for "
                             "moving flags (without it the camera is taken as static)")
    parser.add_argument("--moving-threshold", type=float, default=2.0, help="metres (default 2)")
    parser.add_argument("--max-distance", type=float, default=2.0, help="--tracking match gate in metres")


def parse_bins(items: list[str]) -> list[tuple[float, float]]:
    """'0-30' -> (0, 30); '50+' -> (50, inf)."""
    out = []
    for it in items:
        try:
            if it.endswith("+"):
                out.append((float(it[:-1]), math.inf))
            else:
                lo, hi = it.split("-")
                out.append((float(lo), float(hi)))
        except ValueError:
            raise SystemExit(f"bad distance bin {it!r}: use LOW-HIGH or LOW+ in metres") from None
    return out


def run(args: argparse.Namespace) -> int:
    if args.tracking:
        return _run_tracking(args)
    if args.labels:
        return _run_labels(args)
    return _run_kitti(args)


def _json_beside(out: str, suffix: str) -> Path:
    """The JSON file beside ``--json OUT`` with ``suffix`` in place of ``.json`` (``.ranges.json``, ...)."""
    p = Path(out)
    return p.with_name(p.name[:-5] + suffix) if p.name.endswith(".json") else p.with_name(p.name + suffix)


def _error_analysis(args, gt: dict, pred: dict, thresholds: tuple[float, ...]) -> int:
    """``--error-analysis``: the oracle tables, one per class, and their JSON; ``gt`` / ``pred``:
    frame name -> objects, as the KITTI mode read them."""
    from plot_train.data.atomic import atomic_write_json
    from plot_train.eval.error_analysis import camera_centres, oracle_ap, oracle_table

    names = list(gt)
    calib_dir = Path(args.calib) if args.calib else Path(args.gt).resolve().parent / "calib"
    cams = None
    if calib_dir.is_dir():
        missing = [n for n in names if not (calib_dir / f"{n}.txt").is_file()]
        if missing:
            print(f"error: --error-analysis: no calib file {calib_dir / (missing[0] + '.txt')} "
                  f"({len(missing)} of {len(names)} frames lack one)", file=sys.stderr)
            return 2
        cams = camera_centres(calib_dir, names)
    elif args.calib:
        print(f"error: --calib folder not found: {args.calib}", file=sys.stderr)
        return 2
    else:
        print(f"note: no calib folder at {calib_dir}: the error analysis's rays start at the rectified origin",
              file=sys.stderr)
    res = oracle_ap(gt, pred, cams, classes=tuple(args.classes), iou_thresholds=thresholds)
    for cls in args.classes:
        print()
        print(oracle_table({"predictions": res}, cls=cls, ious=tuple(str(t) for t in thresholds)))
    if args.json:
        atomic_write_json(_json_beside(args.json, ".error_analysis.json"), res)
    return 0


def _run_kitti(args) -> int:
    from plot_train.data.atomic import atomic_write_json
    from plot_train.eval import report
    from plot_train.eval.kitti_ap import DEFAULT_RANGES, KittiEvalConfig, evaluate_kitti, range_label
    from plot_train.eval.labelset import LabelSet, list_frames, read_label_folder

    try:
        thresholds = tuple(float(t) for t in args.iou)
    except ValueError:
        print(f"error: --iou values must be numbers, got {args.iou}", file=sys.stderr)
        return 2
    ranges = None
    if args.ranges is not None:
        ranges = tuple(parse_bins(args.ranges)) if args.ranges else DEFAULT_RANGES
    names = list_frames(args.gt, args.split)
    if not names:
        print(f"error: no ground-truth label files (NNNNNN.txt) in {args.gt}"
              + (f" for split {args.split}" if args.split else "")
              + " (a synthetic world's per-frame labels are WORLD/object/training/label_2)", file=sys.stderr)
        return 2
    from pathlib import Path as _Path

    if not _Path(args.pred).is_dir():
        print(f"error: prediction folder not found: {args.pred}", file=sys.stderr)
        return 2
    missing = sum(not (_Path(args.pred) / f"{n}.txt").is_file() for n in names)
    if missing:
        # the devkit stops on a missing file; we count it as a frame without detections, and say so
        print(f"note: {missing} of {len(names)} frames have no prediction file in {args.pred}: "
              "counted as frames without detections", file=sys.stderr)
    gt_objects = read_label_folder(args.gt, names, detections=False)
    det_objects = read_label_folder(args.pred, names, detections=True, default_score=args.default_score)
    gt, det = LabelSet.from_objects(gt_objects, names), LabelSet.from_objects(det_objects, names)
    class_iou = None
    if args.class_iou:
        class_iou = {}
        for item in args.class_iou:
            cls, _, vals = item.partition(":")
            try:
                class_iou[cls] = tuple((float(v), v) for v in vals.split(",") if v)
            except ValueError:
                print(f"error: bad --class-iou entry {item!r}: use CLASS:IOU[,IOU]", file=sys.stderr)
                return 2
            if not class_iou[cls]:
                print(f"error: bad --class-iou entry {item!r}: use CLASS:IOU[,IOU]", file=sys.stderr)
                return 2
    cfg = KittiEvalConfig(classes=tuple(args.classes), iou_thresholds=thresholds,
                          iou_labels=tuple(args.iou), ranges=ranges, class_iou=class_iou)
    res = evaluate_kitti(gt, det, cfg)
    print(f"{len(names)} frames, {len(gt)} ground-truth rows, {len(det)} detections\n")
    print(report.paper_table(res, "R40"))
    print()
    print(report.full_table(res))
    by_range = {}
    if ranges:
        for r in ranges:
            lab = range_label(r)
            print()
            print(report.paper_table(res, "R40", lab))
            by_range[lab] = res.to_json(lab)
    if args.json:
        atomic_write_json(args.json, res.to_json())
        if ranges:
            atomic_write_json(_json_beside(args.json, ".ranges.json"), by_range)
    if args.error_analysis:
        return _error_analysis(args, dict(zip(names, gt_objects)), dict(zip(names, det_objects)), thresholds)
    return 0


def _tracking_to_labelset(gt_dir, pred_dir, poses_dir, default_score):
    """Tracking folders -> (gt LabelSet, pred LabelSet, gt moving flags | None)."""
    import numpy as np

    from plot_train.data.kitti.poses import read_poses
    from plot_train.data.kitti.tracking import read_tracking_labels
    from plot_train.eval.labelset import LabelSet

    seqs = sorted(p.stem for p in Path(gt_dir).glob("*.txt"))
    if not seqs:
        raise FileNotFoundError(f"no sequence files (*.txt) in {gt_dir}")
    g_frames, p_frames, names, track_keys = [], [], [], []
    positions: dict = {}
    for s in seqs:
        g = read_tracking_labels(Path(gt_dir) / f"{s}.txt")
        pp = Path(pred_dir) / f"{s}.txt"
        p = read_tracking_labels(pp) if pp.is_file() else {}
        poses = read_poses(Path(poses_dir) / f"{s}.txt") if poses_dir else None
        for f in sorted(set(g) | set(p)):
            names.append(f"{s}/{f:06d}")
            gl = [o for tid, o in g.get(f, [])]
            g_frames.append(gl)
            track_keys.append([(s, tid) for tid, o in g.get(f, [])])
            pl = [o for tid, o in p.get(f, [])]
            for o in pl:
                if o.score is None:
                    if default_score is None:
                        raise ValueError(f"{pp}: frame {f}: label without score; pass --default-score")
                    o.score = default_score
            p_frames.append(pl)
            for tid, o in g.get(f, []):
                loc = o.location
                if poses is not None:
                    if f >= len(poses):
                        raise ValueError(f"{poses_dir}/{s}.txt has {len(poses)} poses, frame {f} needs more")
                    loc = poses[f, :3, :3] @ loc + poses[f, :3, 3]
                positions.setdefault((s, tid), []).append(loc)
    gt = LabelSet.from_objects(g_frames, names)
    pred = LabelSet.from_objects(p_frames, names)
    keys = [k for frame in track_keys for k in frame]
    return gt, pred, positions, keys, np


def _run_labels(args) -> int:
    import json

    import numpy as np

    from plot_train.data.atomic import atomic_write_json
    from plot_train.eval import report
    from plot_train.eval.kitti_ap import range_label
    from plot_train.eval.label_accuracy import (
        LabelAccuracyConfig,
        accuracy_to_json,
        evaluate_label_accuracy,
        moving_from_tracks,
    )
    from plot_train.eval.labelset import list_frames, load_label_folder

    bins = tuple((range_label(b), b[0], b[1]) for b in parse_bins(args.bins))
    cfg = LabelAccuracyConfig(classes=tuple(args.classes), bins=bins, moving_threshold=args.moving_threshold)
    moving = None
    if args.format == "tracking":
        gt, pred, positions, keys, _ = _tracking_to_labelset(args.gt, args.pred, args.poses, args.default_score)
        flags = moving_from_tracks(positions, args.moving_threshold)
        moving = np.array([flags.get(k, False) for k in keys], dtype=bool)
        if not args.poses:
            print("note: no --poses given; moving flags assume a static camera")
    else:
        names = list_frames(args.gt, args.split)
        gt = load_label_folder(args.gt, names, detections=False)
        pred = load_label_folder(args.pred, names, detections=True, default_score=args.default_score)
        if args.gt_moving:
            spec = json.loads(Path(args.gt_moving).read_text())
            flat = []
            for fi, name in enumerate(names):
                n = int((gt.frame == fi).sum())
                vals = spec.get(name, [False] * n)
                if len(vals) != n:
                    raise ValueError(f"{args.gt_moving}: frame {name} has {len(vals)} flags, {n} gt lines")
                flat += [bool(v) for v in vals]
            moving = np.array(flat, dtype=bool)
    table = accuracy_to_json(evaluate_label_accuracy(gt, pred, cfg, gt_moving=moving))
    print(report.label_accuracy_table(table))
    if args.json:
        atomic_write_json(args.json, table)
    return 0


def _run_tracking(args) -> int:
    from plot_train.data.atomic import atomic_write_json
    from plot_train.data.kitti.tracking import read_tracking_labels
    from plot_train.eval import report
    from plot_train.eval.tracking import evaluate_tracking, tracking_to_json

    gt_dir, pred_dir = Path(args.gt), Path(args.pred)
    seqs = sorted(p.stem for p in gt_dir.glob("*.txt"))
    if not seqs:
        print(f"error: no sequence files (*.txt) in {gt_dir}", file=sys.stderr)
        return 2
    sequences = {}
    for s in seqs:
        pp = pred_dir / f"{s}.txt"
        sequences[s] = (read_tracking_labels(gt_dir / f"{s}.txt"), read_tracking_labels(pp) if pp.is_file() else {})
    out = {}
    for cls in args.classes:
        res = tracking_to_json(evaluate_tracking(sequences, classes=(cls,), max_distance=args.max_distance))
        print(f"**{cls}** (BEV centre gate {args.max_distance:g} m)\n")
        print(report.tracking_table(res))
        print()
        out[cls] = res
    if args.json:
        atomic_write_json(args.json, out)
    return 0
