"""Benchmark the DIS flow tracker against true correspondences; prints markdown tables (medians).

Synthetic world (exact truth): for a query pixel of frame t with depth z and instance id k, its
3D point X = z K^-1 (u, v, 1) moves to frame s by the camera poses (background, k = 0:
X_s = inv(cam_s -> cam_0) (cam_t -> cam_0) X) or by the object's box poses (k > 0:
X_s = A_s inv(A_t) X with A = [R_y(ry) | bottom centre] from gt.npz box7). It is truly visible in
s when it projects inside the image onto the same instance with a depth within 3 % + 5 cm of its
own. Median end-point error (EPE, px) after 1, 5 and 19 frames over the truly visible points,
visibility precision / recall over all (query, frame) pairs, frames/s of the whole tracker.

Real KITTI raw clip: forward-backward survival after 1 / 5 / 19 frames, seconds per frame, and
EPE of static points against a LiDAR reference: Velodyne points (vehicle clusters removed) of
frame t moved to frame s with the ICP trajectory (plot_train.data.loaders.lidar_odometry), split
into points above the road and road points (within 30 cm of the RANSAC ground plane), because
DIS flow on the textureless asphalt is far worse than on facades, poles and trees.

    .venv/bin/python tools/bench_flow.py --synth /tmp/w --real ../shared/data/kitti_raw_clip
    (write a world first: plot-train synth --out /tmp/w --sequences 2 --frames 40 --seed 3)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

STEPS = (1, 5, 19)


def _rigid(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def true_correspondences(gt, t: int, pts: np.ndarray, targets: list[int]):
    """Exact positions and visibility in frames ``targets`` of integer pixels ``pts`` (N, 2) of frame t.

    Returns (pos (S, N, 2), vis (S, N) bool, valid (N,) bool: the pixel has depth, ids (N,) instance).
    """
    from plot_train.geometry.rotations import yaw_to_matrix

    K = gt.K
    depth_t, inst_t = gt.depth(t), gt.instance(t)
    u, v = pts[:, 0].astype(int), pts[:, 1].astype(int)
    z = depth_t[v, u].astype(np.float64)
    ids = inst_t[v, u]
    valid = z > 0
    X = np.linalg.solve(K, np.c_[u, v, np.ones(len(u))].T).T * z[:, None]
    H, W = depth_t.shape
    pos = np.zeros((len(targets), len(pts), 2))
    vis = np.zeros((len(targets), len(pts)), bool)
    for j, s in enumerate(targets):
        Xs = np.empty_like(X)
        bg = ids == 0
        M = np.linalg.inv(gt.poses[s]) @ gt.poses[t]
        Xs[bg] = X[bg] @ M[:3, :3].T + M[:3, 3]
        for k in np.unique(ids[~bg]):
            a = gt.index_of_track(int(k) - 1)
            bt, bs = gt.box7[t, a], gt.box7[s, a]
            A = _rigid(yaw_to_matrix(bs[6]), bs[:3]) @ np.linalg.inv(_rigid(yaw_to_matrix(bt[6]), bt[:3]))
            m = ids == k
            Xs[m] = X[m] @ A[:3, :3].T + A[:3, 3]
        zs = Xs[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (Xs @ K.T)[:, :2] / zs[:, None]
        pos[j] = uv
        ui, vi = np.floor(uv[:, 0] + 0.5), np.floor(uv[:, 1] + 0.5)
        inside = (zs > 0.1) & (ui >= 0) & (ui < W) & (vi >= 0) & (vi < H) & valid
        ui, vi = np.where(inside, ui, 0).astype(int), np.where(inside, vi, 0).astype(int)
        ds = gt.depth(s)[vi, ui]
        same = gt.instance(s)[vi, ui] == ids
        vis[j] = inside & same & (np.abs(ds - zs) < 0.03 * zs + 0.05)
    return pos, vis, valid, ids


def bench_synthetic(root: str, presets: list[str], window: int, grid: int) -> list[dict]:
    from plot_train.data.synthetic.loader import list_sequences, load_synthetic_sequence
    from plot_train.perception.flow import FlowTracker

    rows = []
    for preset in presets:
        acc = {"bg": {k: [] for k in STEPS}, "obj": {k: [] for k in STEPS}, "both": {k: [] for k in STEPS}}
        tp = fp = fn = 0
        frames_done, seconds = 0, 0.0
        for name in list_sequences(root):
            frames_all, gt = load_synthetic_sequence(root, name)
            for start in range(0, gt.frames - window + 1, window):
                frames = frames_all[start:start + window]
                H, W = frames[0].height, frames[0].width
                xs, ys = np.meshgrid(np.arange(grid // 2, W, grid), np.arange(grid // 2, H, grid))
                pts = np.c_[xs.ravel(), ys.ravel()]
                # Denser queries on objects, which the grid samples thinly.
                inst = gt.instance(start)
                ov, ou = np.nonzero(inst[::4, ::4] > 0)
                pts = np.r_[pts, np.c_[ou * 4, ov * 4]]
                targets = list(range(start, start + window))
                pos, vis, valid, ids = true_correspondences(gt, start, pts, targets)
                pts, pos, vis, ids = pts[valid], pos[:, valid], vis[:, valid], ids[valid]
                tracker = FlowTracker(preset=preset)
                t0 = time.perf_counter()
                out = tracker.track(frames, np.c_[np.zeros(len(pts)), pts].astype(np.float32))
                seconds += time.perf_counter() - t0
                frames_done += window
                err = np.linalg.norm(out.tracks - pos, axis=2)
                for k in STEPS:
                    if k >= window:
                        continue
                    m = vis[k]
                    acc["bg"][k].append(err[k][m & (ids == 0)])
                    acc["obj"][k].append(err[k][m & (ids > 0)])
                    acc["both"][k].append(err[k][m & out.visibility[k]])
                pv, tv = out.visibility[1:], vis[1:]
                tp += int((pv & tv).sum())
                fp += int((pv & ~tv).sum())
                fn += int((~pv & tv).sum())
        row = {"preset": preset, "fps": frames_done / max(seconds, 1e-9),
               "precision": tp / max(tp + fp, 1), "recall": tp / max(tp + fn, 1)}
        for part in ("bg", "obj", "both"):
            for k in STEPS:
                e = np.concatenate(acc[part][k]) if acc[part][k] else np.zeros(0)
                row[f"{part}{k}"] = float(np.median(e)) if e.size else float("nan")
                row[f"n_{part}{k}"] = int(e.size)
        rows.append(row)
    return rows


def bench_real(clip: str, preset: str, grid: int) -> dict:
    from plot_train.data.loaders.kitti_raw import load_kitti_raw
    from plot_train.data.loaders.lidar_odometry import (
        ground_plane,
        lidar_reference_trajectory,
        vehicle_clusters,
    )
    from plot_train.data.loaders.velodyne import read_velodyne_bin, transform_points
    from plot_train.perception.flow import FlowTracker

    seq = load_kitti_raw(clip)[0]
    t0 = time.perf_counter()
    ref = lidar_reference_trajectory(seq, remove_vehicles=True)
    icp_seconds = time.perf_counter() - t0
    poses = ref["poses"]
    survive = {k: [] for k in STEPS}
    epe = {k: [] for k in STEPS}
    epe_ground = {k: [] for k in STEPS}
    seconds, frames_done = 0.0, 0
    for start in range(0, len(seq) - 19, 20):
        frames = seq.frames(range(start, start + 20))
        H, W = frames[0].height, frames[0].width
        xs, ys = np.meshgrid(np.arange(grid // 2, W, grid), np.arange(grid // 2, H, grid))
        grid_pts = np.c_[xs.ravel(), ys.ravel()]
        # Static LiDAR points of the first frame (vehicle clusters removed), as pixel queries.
        rec = seq.records[start]
        scan = read_velodyne_bin(rec.lidar_path)
        keep = np.ones(len(scan), bool)
        for idx in vehicle_clusters(scan):
            keep[idx] = False
        plane = ground_plane(scan)
        ground = (scan[:, :3] @ plane[:3] + plane[3]) < 0.3  # road: within 30 cm of the RANSAC plane
        X = transform_points(seq.velo_to_cam, scan[keep, :3].astype(np.float64))
        ground = ground[keep]
        front = X[:, 2] > 2.0
        X, ground = X[front], ground[front]
        uv = X @ rec.K.T
        uv = uv[:, :2] / uv[:, 2:]
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < W - 1) & (uv[:, 1] >= 0) & (uv[:, 1] < H - 1)
        X, uv, ground = X[inside], uv[inside], ground[inside]
        q = np.r_[grid_pts, uv]
        tracker = FlowTracker(preset=preset)
        t1 = time.perf_counter()
        out = tracker.track(frames, np.c_[np.zeros(len(q)), q].astype(np.float32))
        seconds += time.perf_counter() - t1
        frames_done += 20
        ng = len(grid_pts)
        for k in STEPS:
            survive[k].append(out.visibility[k, :ng])
            M = np.linalg.inv(poses[start + k]) @ poses[start]
            Xs = X @ M[:3, :3].T + M[:3, 3]
            p = Xs @ rec.K.T
            p = p[:, :2] / p[:, 2:]
            ok = out.visibility[k, ng:] & (p[:, 0] >= 0) & (p[:, 0] < W) & (p[:, 1] >= 0) & (p[:, 1] < H)
            e = np.linalg.norm(out.tracks[k, ng:] - p, axis=1)
            epe[k].append(e[ok & ~ground])
            epe_ground[k].append(e[ok & ground])
    row = {"preset": preset, "s_per_frame": seconds / frames_done, "icp_s": icp_seconds,
           "icp_forward_m": float(poses[-1][2, 3])}
    for k in STEPS:
        row[f"survive{k}"] = float(np.concatenate(survive[k]).mean())
        e = np.concatenate(epe[k])
        row[f"lidar_epe{k}"] = float(np.median(e)) if e.size else float("nan")
        e = np.concatenate(epe_ground[k])
        row[f"ground_epe{k}"] = float(np.median(e)) if e.size else float("nan")
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--synth", help="a synthetic world folder (plot-train synth --out ...)")
    ap.add_argument("--real", help="the KITTI raw clip folder (../shared/data/kitti_raw_clip)")
    ap.add_argument("--presets", nargs="+", default=["medium", "fast"])
    ap.add_argument("--window", type=int, default=20)
    ap.add_argument("--grid", type=int, default=24, help="query grid spacing, px")
    args = ap.parse_args()
    import cv2

    cv2.setNumThreads(1)
    if args.synth:
        rows = bench_synthetic(args.synth, args.presets, args.window, args.grid)
        print(f"\nFlow tracker vs exact synthetic correspondences ({args.synth}, {args.window}-frame windows; "
              "median EPE px over truly visible points; one core)\n")
        print("| preset | bg EPE @1 | @5 | @19 | object EPE @1 | @5 | @19 | EPE (tracker-visible) @1 | @5 | @19 "
              "| vis precision | vis recall | frames/s |")
        print("|---|" + "---|" * 12)
        for r in rows:
            print(f"| {r['preset']} | {r['bg1']:.2f} | {r['bg5']:.2f} | {r['bg19']:.2f} | {r['obj1']:.2f} | "
                  f"{r['obj5']:.2f} | {r['obj19']:.2f} | {r['both1']:.2f} | {r['both5']:.2f} | {r['both19']:.2f} | "
                  f"{r['precision']:.3f} | {r['recall']:.3f} | {r['fps']:.1f} |")
        print("\npoints per cell (bg / obj @1,5,19): " + "; ".join(
            f"{r['preset']}: " + " ".join(f"{r[f'n_bg{k}']}/{r[f'n_obj{k}']}" for k in STEPS) for r in rows))
    if args.real:
        print(f"\nFlow tracker on the real KITTI raw clip ({args.real}; 20-frame windows, one core)\n")
        print("| preset | FB-visible @1 | @5 | @19 | static above-ground EPE vs LiDAR/ICP @1 | @5 | @19 "
              "| road EPE @1 | @5 | @19 | s/frame |")
        print("|---|" + "---|" * 10)
        for p in args.presets:
            r = bench_real(args.real, p, args.grid)
            print(f"| {p} | {r['survive1']:.3f} | {r['survive5']:.3f} | {r['survive19']:.3f} | {r['lidar_epe1']:.2f} | "
                  f"{r['lidar_epe5']:.2f} | {r['lidar_epe19']:.2f} | {r['ground_epe1']:.2f} | {r['ground_epe5']:.2f} | "
                  f"{r['ground_epe19']:.2f} | {r['s_per_frame']:.3f} |")
        print(f"\nLiDAR ICP reference: {r['icp_s']:.1f} s for the clip (clusters + ICP), "
              f"forward travel {r['icp_forward_m']:.2f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
