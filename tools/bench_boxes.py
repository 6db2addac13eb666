"""Benchmark the ``boxes`` segmenter: depth-refined masks vs raw box masks against true instance masks.

Synthetic world: every labelled (non-DontCare) object's 2D box from ``label_02.txt``, the frame's
depth (exact; exact with 5 % multiplicative noise; and LiDAR-like: exact depth kept on every 5th
row and 2nd column only), masks compared with the true instance mask (instance == track id + 1).
Prints mean IoU of the refined masks and of the raw boxes, and how often the fallback was used.

Real KITTI raw clip: boxes of Velodyne vehicle clusters (plot_train.data.loaders.lidar_odometry)
with LiDAR depth; no true masks there, so the score is the fraction of the box's LiDAR pixels that
belong to the cluster (precision on LiDAR samples) and the fraction of the cluster's LiDAR pixels
inside the mask (recall), for the refined and the raw box.

    .venv/bin/python tools/bench_boxes.py --synth /tmp/w --real ../shared/data/kitti_raw_clip
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 0.0


def depth_variants(depth: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
    noisy = depth * rng.normal(1.0, 0.05, depth.shape).astype(np.float32)
    sparse = np.zeros_like(depth)
    sparse[::5, ::2] = depth[::5, ::2]
    return {"exact": depth, "noise 5%": np.where(depth > 0, noisy, 0).astype(np.float32), "sparse (LiDAR-like)": sparse}


def bench_synthetic(root: str, every: int, seed: int) -> dict:
    from plot_train.data.synthetic.loader import list_sequences, load_truth
    from plot_train.perception.boxes import box_mask, refine_boxes

    rng = np.random.default_rng(seed)
    res: dict[str, dict[str, list]] = {}
    raw_ious: list[float] = []
    seconds = 0.0
    n_frames = 0
    for name in list_sequences(root):
        gt = load_truth(root, name)
        for t in range(0, gt.frames, every):
            objs = [(tid, o) for tid, o in gt.labels.get(t, []) if o.type != "DontCare"]
            if not objs:
                continue
            inst = gt.instance(t)
            depth = gt.depth(t).astype(np.float32)
            H, W = depth.shape
            boxes = np.stack([o.bbox for _, o in objs])
            truth = [inst == tid + 1 for tid, _ in objs]
            raw_ious += [_iou(box_mask(b, W, H), m) for b, m in zip(boxes, truth)]
            for vname, d in depth_variants(depth, rng).items():
                t0 = time.perf_counter()
                masks, src, _ = refine_boxes(boxes, d)
                seconds += time.perf_counter() - t0
                r = res.setdefault(vname, {"iou": [], "fallback": []})
                r["iou"] += [_iou(m, tm) for m, tm in zip(masks, truth)]
                r["fallback"] += [s == "eroded_box" for s in src]
            n_frames += 1
    return {"raw": float(np.mean(raw_ious)), "n": len(raw_ious), "frames": n_frames,
            "ms_per_frame": 1000 * seconds / max(1, n_frames * 3),
            "variants": {k: (float(np.mean(v["iou"])), float(np.mean(v["fallback"]))) for k, v in res.items()}}


def bench_real(clip: str, frames: int) -> dict:
    from plot_train.data.loaders.kitti_raw import load_kitti_raw
    from plot_train.data.loaders.lidar_odometry import clusters_to_boxes2d, vehicle_clusters
    from plot_train.data.loaders.velodyne import read_velodyne_bin, transform_points
    from plot_train.perception.boxes import box_mask, refine_boxes
    from plot_train.perception.lidar import LidarDepth

    seq = load_kitti_raw(clip)[0]
    depth_est = LidarDepth.from_sequences([seq])
    prec_ref, prec_raw, rec_ref, rec_raw = [], [], [], []
    for i in range(0, len(seq), max(1, len(seq) // frames)):
        frame = seq.frame(i)
        H, W = frame.height, frame.width
        scan = read_velodyne_bin(seq.records[i].lidar_path)
        clusters = vehicle_clusters(scan)
        boxes, kept = clusters_to_boxes2d(scan, clusters, seq.velo_to_cam, frame.K, W, H)
        if not len(boxes):
            continue
        depth = depth_est.estimate(frame).depth
        masks, _, _ = refine_boxes(boxes, depth)
        # Which LiDAR pixels belong to which cluster (by projecting each cluster's points).
        owner = np.full((H, W), -1)
        for j, ci in enumerate(kept):
            P = transform_points(seq.velo_to_cam, scan[clusters[ci], :3].astype(np.float64))
            P = P[P[:, 2] > 0.5]
            uv = P @ frame.K.T
            u = np.floor(uv[:, 0] / uv[:, 2] + 0.5).astype(int)
            v = np.floor(uv[:, 1] / uv[:, 2] + 0.5).astype(int)
            ok = (u >= 0) & (u < W) & (v >= 0) & (v < H)
            owner[v[ok], u[ok]] = j
        valid = depth > 0
        for j in range(len(boxes)):
            own = valid & (owner == j)
            for mask, acc, rec in ((masks[j], prec_ref, rec_ref), (box_mask(boxes[j], W, H), prec_raw, rec_raw)):
                sel = mask & valid
                if sel.any() and own.any():
                    acc.append(float((owner[sel] == j).mean()))
                    rec.append(float((mask & own).sum() / own.sum()))
    return {"refined": float(np.mean(prec_ref)), "raw": float(np.mean(prec_raw)), "n": len(prec_raw),
            "recall_refined": float(np.mean(rec_ref)), "recall_raw": float(np.mean(rec_raw))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--synth")
    ap.add_argument("--real")
    ap.add_argument("--every", type=int, default=2, help="use every n-th synthetic frame")
    ap.add_argument("--real-frames", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.synth:
        r = bench_synthetic(args.synth, args.every, args.seed)
        print(f"\nBox masks vs true instance masks ({args.synth}: {r['n']} labelled objects in {r['frames']} frames)\n")
        print("| depth given to the segmenter | mean IoU refined | mean IoU raw box | fallback (eroded box) |")
        print("|---|---|---|---|")
        for k, (iou, fb) in r["variants"].items():
            print(f"| {k} | {iou:.3f} | {r['raw']:.3f} | {100 * fb:.1f} % |")
        print(f"\nrefinement time: {r['ms_per_frame']:.1f} ms per frame (all boxes of a frame)")
    if args.real:
        r = bench_real(args.real, args.real_frames)
        print(f"\nReal clip, LiDAR vehicle-cluster boxes with LiDAR depth ({r['n']} boxes): fraction of a mask's "
              "LiDAR pixels on its own cluster\n")
        print("| mask | precision on LiDAR pixels | recall of the cluster's LiDAR pixels |\n|---|---|---|")
        print(f"| depth-refined | {r['refined']:.3f} | {r['recall_refined']:.3f} |")
        print(f"| raw box | {r['raw']:.3f} | {r['recall_raw']:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
