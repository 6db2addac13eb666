"""Benchmark of the KITTI AP evaluator on a KITTI-val-sized set (3,769 frames).

Ground truth: real KITTI object training labels (``/work/shared/data/kitti_object_labels/
label_2.tar.gz``, extracted to a temporary folder, never into the repository), the first
``--frames`` files in name order. Detections: perturbed copies of the ground truth (see
:func:`make_detections`), seeded.

    OMP_NUM_THREADS=1 .venv/bin/python tools/bench_eval.py --frames 3769 --repeats 3

prints a markdown table of median wall times (one core: run with OMP_NUM_THREADS=1 and
taskset -c 0 when available).

``--write-folders DIR`` also writes the ground-truth / detection folders (renamed 000000...)
so that other evaluators (e.g. the official devkit) can run on exactly the same files.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plot_train.data.kitti.objects import KittiObject  # noqa: E402
from plot_train.eval.kitti_ap import KittiEvalConfig, evaluate_kitti  # noqa: E402
from plot_train.eval.labelset import list_frames, load_label_folder  # noqa: E402

LABELS_TAR = Path("/work/shared/data/kitti_object_labels/label_2.tar.gz")


def extract_labels(dest: Path) -> Path:
    """Extract the KITTI label archive into ``dest`` (once); returns the label_2 folder."""
    out = dest / "label_2"
    if not out.is_dir() or len(list(out.glob("*.txt"))) < 7481:
        with tarfile.open(LABELS_TAR) as tar:
            tar.extractall(dest, filter="data")
    return out


def make_detections(objects: list[KittiObject], rng: np.random.Generator,
                    pool: list[KittiObject]) -> list[KittiObject]:
    """Perturbed detections of one frame's ground truth.

    Each non-DontCare object is detected with probability 0.85 (noise on position growing with
    depth, on size, yaw, 2D box; the score falls with the error); 5% of Vans are called Car and
    5% of Pedestrians Cyclist; about one false positive per frame is a randomly placed copy of an
    object from ``pool``.
    """
    out = []
    for o in objects:
        if o.type == "DontCare" or rng.random() > 0.85:
            continue
        z = max(float(o.location[2]), 1.0)
        loc = o.location + rng.normal(0, [0.02 * z, 0.05, 0.04 * z])
        dims = o.dims * (1 + rng.normal(0, 0.06, 3))
        ry = float(o.ry + rng.normal(0, 0.15))
        bbox = o.bbox + rng.normal(0, 4.0, 4)
        alpha = float(o.alpha + rng.normal(0, 0.15))
        err = np.hypot(loc[0] - o.location[0], loc[2] - o.location[2])
        score = float(np.clip(1.0 / (1.0 + err) + rng.normal(0, 0.1), 0.01, 0.999))
        typ = o.type
        if typ == "Van" and rng.random() < 0.05:
            typ = "Car"
        if typ == "Pedestrian" and rng.random() < 0.05:
            typ = "Cyclist"
        out.append(KittiObject(type=typ, truncated=0.0, occluded=0, alpha=alpha, bbox=bbox, dims=dims,
                               location=loc, ry=ry, score=round(score, 4)))
    for _ in range(rng.poisson(1.0)):
        src = pool[rng.integers(len(pool))]
        shift = rng.normal(0, [3.0, 0.2, 5.0])
        du = rng.normal(0, 60.0)
        out.append(KittiObject(type=src.type, truncated=0.0, occluded=0, alpha=src.alpha,
                               bbox=src.bbox + np.array([du, 0, du, 0]), dims=src.dims,
                               location=src.location + shift, ry=src.ry,
                               score=round(float(rng.uniform(0.01, 0.6)), 4)))
    return out


def format_line(o: KittiObject) -> str:
    vals = [o.truncated, o.occluded, o.alpha, *o.bbox, *o.dims, *o.location, o.ry]
    s = f"{o.type} {vals[0]:.2f} {int(vals[1])} " + " ".join(f"{v:.2f}" for v in vals[2:])
    if o.score is not None:
        s += f" {o.score:.4f}"
    return s


def build_sets(label_dir: Path, n_frames: int, seed: int) -> tuple[list[str], list, list]:
    names = list_frames(label_dir)[:n_frames]
    gt_set = load_label_folder(label_dir, names, detections=False)
    # Rebuild per-frame object lists from the set for the perturbation.
    frames = [[] for _ in names]
    for k in range(len(gt_set)):
        frames[gt_set.frame[k]].append(KittiObject(
            type=str(gt_set.type[k]), truncated=gt_set.truncated[k], occluded=int(gt_set.occluded[k]),
            alpha=gt_set.alpha[k], bbox=gt_set.bbox[k], dims=gt_set.box7[k, 3:6],
            location=gt_set.box7[k, :3], ry=gt_set.box7[k, 6]))
    rng = np.random.default_rng(seed)
    pool = [o for objs in frames for o in objs if o.type in ("Car", "Pedestrian", "Cyclist", "Van")]
    dets = [make_detections(objs, rng, pool) for objs in frames]
    return names, frames, dets


def write_folders(out: Path, frames: list, dets: list) -> None:
    (out / "gt").mkdir(parents=True, exist_ok=True)
    (out / "pred").mkdir(parents=True, exist_ok=True)
    for i, (g, d) in enumerate(zip(frames, dets)):
        (out / "gt" / f"{i:06d}.txt").write_text("".join(format_line(o) + "\n" for o in g))
        (out / "pred" / f"{i:06d}.txt").write_text("".join(format_line(o) + "\n" for o in d))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3769)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workdir", default=os.path.join(tempfile.gettempdir(), "plot_train_bench_eval"))
    ap.add_argument("--write-folders", default=None)
    args = ap.parse_args(argv)

    label_dir = extract_labels(Path(args.workdir))
    names, frames, dets = build_sets(label_dir, args.frames, args.seed)
    folder = Path(args.write_folders or Path(args.workdir) / f"set_{args.frames}_{args.seed}")
    write_folders(folder, frames, dets)
    fnames = [f"{i:06d}" for i in range(len(frames))]

    cfg = KittiEvalConfig(classes=("Car", "Pedestrian"), iou_thresholds=(0.5, 0.3))
    cfg_r = KittiEvalConfig(classes=("Car", "Pedestrian"), iou_thresholds=(0.5, 0.3),
                            ranges=((0.0, 30.0), (30.0, 50.0), (50.0, float("inf"))))
    wall = {"load": [], "eval": [], "range": []}
    cpu = {"load": [], "eval": [], "range": []}
    for _ in range(args.repeats):
        for key in ("load", "eval", "range"):
            t0, c0 = time.perf_counter(), time.process_time()
            if key == "load":
                gt = load_label_folder(folder / "gt", fnames, detections=False)
                det = load_label_folder(folder / "pred", fnames, detections=True)
            elif key == "eval":
                res = evaluate_kitti(gt, det, cfg)
            else:
                evaluate_kitti(gt, det, cfg_r)
            wall[key].append(time.perf_counter() - t0)
            cpu[key].append(time.process_time() - c0)
    names_ = {"load": "read 2 label folders (plot_train.data.kitti.labels)",
              "eval": "AP: Car+Ped, IoU 0.5+0.3, bbox/bev/3d/aos, R40+R11, Easy/Mod/Hard",
              "range": "the same + range breakdown (3 bins)"}
    print(f"{len(frames)} frames, {len(gt)} GT objects, {len(det)} detections, median of {args.repeats}\n")
    print("| step | CPU s (median) | wall s (median) |\n|---|---|---|")
    for key in ("load", "eval", "range"):
        print(f"| {names_[key]} | {statistics.median(cpu[key]):.2f} | {statistics.median(wall[key]):.2f} |")
    j = res.to_json()
    print("\nCar 3d R40 @0.5:", j["Car"]["3d"]["R40"]["0.5"], " Car bev R40 @0.5:", j["Car"]["bev"]["R40"]["0.5"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
