"""PLOT's camera motion on the real KITTI raw clip against a LiDAR ICP reference; prints markdown tables.

The camera-motion stage exactly as the labeler runs it (``plot_train.plot.pipeline.run_perception``
then ``plot_train.plot.camera_motion.estimate_camera_motion`` with the PlotConfig values that
``label_from_perception`` passes): background queries sampled outside the object masks (dilated by
``background_margin``), tracked through the window with the OpenCV DIS ``FlowTracker``, lifted with
the ``lidar`` depth backend (Velodyne scans projected into camera 2), Umeyama inside RANSAC per frame
against the window's first frame. 20-frame windows (the paper's); windows are chained into one
trajectory the way ``plot-train label`` does it (one extra 2-frame background registration from a
window's first frame to the previous window's last frame, ``plot_train.plot.command._link``) and are
also scored one by one against the reference re-expressed in each window's first camera.

Reference: Open3D point-to-plane ICP between consecutive Velodyne scans with the vehicle clusters
removed (``lidar_reference_trajectory(seq, remove_vehicles=True)``), converted to camera-2 poses.
Errors: ``trajectory_errors`` (ATE after a rigid alignment, mean per-frame relative translation /
rotation error). Runs:
    * ``none``: no segmenter, the background is the whole image (moving vehicles included);
    * ``boxes``: the ``boxes`` segmenter fed with the 2D boxes of the Velodyne vehicle clusters
      (``write_lidar_boxes``), masks refined with the LiDAR depth.
``--depth-fill R`` (diagnosis, not what the labeler does today): the camera-motion stage gets depth
maps in which every empty pixel takes the depth of the nearest LiDAR pixel within R px, unless the
LiDAR depths around it disagree by more than ``--fill-edge`` (relative; a depth edge). It shows what
nearest-valid-depth sampling inside ``plot_train/plot/camera_motion.lift_tracks`` would give (the
LiDAR covers 3.5 % of the pixels, so almost no tracked pixel has depth of its own).

    .venv/bin/python tools/bench_real_motion.py ../shared/data/kitti_raw_clip
    .venv/bin/python tools/bench_real_motion.py ../shared/data/kitti_raw_clip --depth-fill 0 3 --frames 40
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


# ---------------------------------------------------------------------------------- depth fill (diagnosis)
def fill_depth_nearest(depth: np.ndarray, radius: float, edge: float = 0.1) -> np.ndarray:
    """(H, W) metres, 0 invalid -> a copy where each invalid pixel takes its nearest valid pixel's
    depth if that one lies within ``radius`` px and all valid depths in the (2r+1)^2 square around
    the pixel agree within ``edge`` of their minimum (else it stays 0: a depth edge, where the
    nearest sample may belong to the other surface). ``radius`` <= 0 returns the input unchanged."""
    from scipy.ndimage import distance_transform_edt, maximum_filter, minimum_filter

    if radius <= 0:
        return depth
    valid = np.isfinite(depth) & (depth > 0)
    if not valid.any():
        return depth
    dist, (iy, ix) = distance_transform_edt(~valid, return_indices=True)
    size = 2 * int(np.ceil(radius)) + 1
    lo = minimum_filter(np.where(valid, depth, np.inf), size=size)
    hi = maximum_filter(np.where(valid, depth, 0.0), size=size)
    ok = (~valid) & (dist <= radius) & np.isfinite(lo) & (hi - lo <= edge * lo)
    out = depth.copy()
    out[ok] = depth[iy[ok], ix[ok]]
    return out


# ---------------------------------------------------------------------------------- runs
@dataclass
class MotionRun:
    """Camera motion of one perception setting over a sequence's windows.

    ``windows[k]``: (start, stop) positions; ``cam_to_ref[k]`` (T_k, 4, 4) camera t -> window's first
    camera; ``links[k]``: (4, 4) window k's first camera -> window k-1's last camera (None for k = 0
    or when the link registration failed: identity used); ``poses`` (T, 4, 4) cam_t -> cam_0 of the
    whole chained sequence. Seconds are wall-clock.
    """

    name: str
    windows: list[tuple[int, int]]
    cam_to_ref: list[np.ndarray]
    links: list[np.ndarray | None]
    poses: np.ndarray
    n_points: list[np.ndarray]
    methods: list[list[str]]
    n_background: list[int]
    bg_visible: list[np.ndarray]  # (T_k,) fraction of the window's background tracks visible (FB-consistent)
    bg_with_depth: list[np.ndarray]  # (T_k,) fraction of visible background tracks with usable depth
    seconds: dict[str, float] = field(default_factory=dict)
    log: list[str] = field(default_factory=list)


def _camera_motion(wp, K, cfg, depth_fill: float, fill_edge: float, visibility_threshold=None):
    """The labeler's camera-motion call on precomputed perception (optionally with filled depth)."""
    from plot_train.plot.camera_motion import estimate_camera_motion

    g = wp.grounding
    bg = g.background
    depths = wp.depths
    if depth_fill > 0:
        depths = np.stack([fill_depth_nearest(d, depth_fill, fill_edge) for d in depths])
    cm = estimate_camera_motion(
        g.tracks.tracks[:, bg], g.tracks.visibility[:, bg], depths, K,
        visibility_threshold=cfg.visibility_threshold if visibility_threshold is None else visibility_threshold,
        max_depth=cfg.background_max_depth, with_scale=cfg.with_scale, threshold=cfg.camera_ransac_threshold,
        iterations=cfg.camera_ransac_iterations, min_common=cfg.camera_min_common, seed=cfg.seed)
    return cm, depths


def run_camera_motion(seq, perception, cfg, *, name: str, window: int | None = None, depth_fill: float = 0.0,
                      fill_edge: float = 0.1, chain: bool = True) -> MotionRun:
    """Camera motion of ``perception`` over ``seq`` (a loaders FrameSequence), window by window.

    Mirrors ``plot-train label``: ``window_spans(len(seq), size, min_last=min(5, size))`` windows,
    ``run_perception`` + ``estimate_camera_motion`` per window, and the 2-frame link between windows
    (object_points=1, visibility threshold 0, as ``plot_train.plot.command._link``).
    """
    from plot_train.data.frames import Window
    from plot_train.data.loaders.windows import window_spans
    from plot_train.plot.camera_motion import lift_tracks
    from plot_train.plot.pipeline import run_perception

    size = int(window or cfg.window)
    spans = window_spans(len(seq), size, min_last=min(5, size))
    out = MotionRun(name, spans, [], [], np.zeros((0, 4, 4)), [], [], [], [], [])
    t_perc = t_cm = t_link = 0.0
    poses: list[np.ndarray] = []
    prev_last = None
    for k, (a, b) in enumerate(spans):
        win = seq.window(a, b)
        K = np.asarray(win.frames[0].K, float)
        t0 = time.perf_counter()
        wp = run_perception(win, perception, cfg)
        t1 = time.perf_counter()
        cm, depths = _camera_motion(wp, K, cfg, depth_fill, fill_edge)
        t2 = time.perf_counter()
        t_perc += t1 - t0
        t_cm += t2 - t1
        g = wp.grounding
        vis = g.tracks.visibility[:, g.background]
        _, z = lift_tracks(g.tracks.tracks[:, g.background], vis, depths, K)
        out.cam_to_ref.append(cm.cam_to_ref)
        out.n_points.append(cm.n_points)
        out.methods.append(list(cm.method))
        out.n_background.append(int(len(g.background)))
        out.bg_visible.append(vis.mean(1) if vis.size else np.zeros(len(win.frames)))
        with np.errstate(invalid="ignore", divide="ignore"):
            out.bg_with_depth.append(np.nan_to_num((z > 0).sum(1) / np.maximum(vis.sum(1), 1)))
        out.log.extend(f"window {k}: {line}" for line in cm.log)
        link = None
        if chain and k > 0 and prev_last is not None:
            t3 = time.perf_counter()
            lw = run_perception(Window(seq.name, [prev_last, win.frames[0]]), perception, cfg.replace(object_points=1))
            lcm, _ = _camera_motion(lw, K, cfg, depth_fill, fill_edge, visibility_threshold=0.0)
            link = lcm.cam_to_ref[1] if lcm.ok[1] else None
            t_link += time.perf_counter() - t3
            if link is None:
                out.log.append(f"window {k}: link to window {k - 1} failed; identity used")
        out.links.append(link)
        base = (poses[-1] @ (link if link is not None else np.eye(4))) if poses else np.eye(4)
        poses.extend(base @ c for c in cm.cam_to_ref)
        prev_last = win.frames[-1]
    out.poses = np.stack(poses)
    n = len(seq)
    out.seconds = {"perception_per_frame": t_perc / n, "camera_motion_per_frame": t_cm / n,
                   "link_per_frame": t_link / n, "total_per_frame": (t_perc + t_cm + t_link) / n}
    return out


def per_window_reference(ref_poses: np.ndarray, span: tuple[int, int]) -> np.ndarray:
    """The reference cam_t -> cam_0 poses of positions [a, b) re-expressed as cam_t -> cam_a."""
    a, b = span
    return np.einsum("ij,tjk->tik", np.linalg.inv(ref_poses[a]), ref_poses[a:b])


def evaluate(run: MotionRun, ref_poses: np.ndarray) -> dict:
    """Errors of ``run`` against the reference (T, 4, 4) cam_t -> cam_0: chained over the whole
    sequence ("chained"), and window by window (mean of the windows' ATE / RTE / RRE)."""
    from plot_train.data.loaders.lidar_odometry import trajectory_errors

    chained = trajectory_errors(run.poses, ref_poses)
    per = [trajectory_errors(c, per_window_reference(ref_poses, s)) for c, s in zip(run.cam_to_ref, run.windows)]
    travel_est = float(np.linalg.norm(run.poses[-1][:3, 3]))
    travel_ref = float(np.linalg.norm(ref_poses[-1][:3, 3]))
    registered = np.concatenate([np.array([m != "held" for m in ms]) for ms in run.methods])
    return {
        "chained": chained,
        "per_window": per,
        "window_mean": {k: float(np.mean([p[k] for p in per])) for k in ("ate_m", "rte_m", "rre_deg")},
        "travel_est_m": travel_est,
        "travel_ref_m": travel_ref,
        "registered_fraction": float(registered.mean()),
        "median_inliers": float(np.median(np.concatenate([n[1:] for n in run.n_points]))),
        "bg_with_depth": float(np.mean(np.concatenate(run.bg_with_depth))),
    }


# ---------------------------------------------------------------------------------- set-up
def load_clip(path: str | Path, frames: int | None = None):
    """The first FrameSequence under ``path`` (a KITTI raw DATE folder or drive), cut to ``frames``."""
    from plot_train.data.loaders.kitti_raw import load_kitti_raw

    seqs = load_kitti_raw(path)
    if not seqs:
        raise FileNotFoundError(f"no KITTI raw drive under {path}")
    seq = seqs[0]
    if frames is not None:
        if frames > len(seq):
            raise ValueError(f"--frames {frames}: the drive {seq.name} has only {len(seq)} frames")
        seq.records = seq.records[:frames]
    return seq


def build_runs(seq, boxes_dir: str | Path, share_tracker: bool = False) -> dict:
    """The two perception bundles: {"none": ..., "boxes": ...} (LiDAR depth, DIS flow).

    ``share_tracker``: one FlowTracker for both, so the second run reuses the cached flows of each
    window (fast tests; timings then do not mean anything for the second run).
    """
    from plot_train.perception.protocols import Perception
    from plot_train.perception.registry import build_perception

    none = build_perception(segmenter="none", depth="lidar", tracker="flow", sequences=[seq])
    boxes = build_perception(segmenter="boxes", depth="lidar", tracker="flow", sequences=[seq],
                             segmenter_options={"boxes": str(boxes_dir)})
    if share_tracker:
        boxes = Perception(segmenter=boxes.segmenter, depth=boxes.depth, tracker=none.tracker)
    return {"none": none, "boxes": boxes}


# ---------------------------------------------------------------------------------- main
def _fmt_row(label, fill, ev, run):
    c, w = ev["chained"], ev["window_mean"]
    return (f"| {label} | {fill} | {c['ate_m']:.3f} | {c['rte_m']:.3f} | {c['rre_deg']:.3f} | {w['ate_m']:.3f} | "
            f"{w['rte_m']:.3f} | {w['rre_deg']:.3f} | {ev['travel_est_m']:.2f} / {ev['travel_ref_m']:.2f} | "
            f"{ev['registered_fraction']:.2f} | {ev['median_inliers']:.0f} | {ev['bg_with_depth']:.3f} | "
            f"{run.seconds['total_per_frame']:.2f} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("clip", help="KITTI raw DATE folder or drive (e.g. ../shared/data/kitti_raw_clip)")
    ap.add_argument("--frames", type=int, default=None, help="use the first N frames (default all)")
    ap.add_argument("--window", type=int, default=None, help="frames per window (default PlotConfig.window, 20)")
    ap.add_argument("--segmenters", nargs="+", default=["none", "boxes"], choices=["none", "boxes"])
    ap.add_argument("--depth-fill", nargs="+", type=float, default=[0.0],
                    help="radii (px) of the nearest-LiDAR-depth fill given to camera motion; 0 = as the labeler")
    ap.add_argument("--fill-edge", type=float, default=0.1, help="relative depth spread that blocks the fill")
    ap.add_argument("--threads", type=int, default=1, help="cv2.setNumThreads")
    args = ap.parse_args()

    import cv2

    from plot_train.data.loaders.lidar_odometry import lidar_reference_trajectory, write_lidar_boxes
    from plot_train.plot.config import PlotConfig

    cv2.setNumThreads(args.threads)
    seq = load_clip(args.clip, args.frames)
    cfg = PlotConfig()
    t0 = time.perf_counter()
    ref = lidar_reference_trajectory(seq, remove_vehicles=True)
    t_ref = (time.perf_counter() - t0) / len(seq)
    with tempfile.TemporaryDirectory() as tmp:
        write_lidar_boxes(ref, seq, Path(tmp) / "boxes")
        rows, logs = [], []
        for fill in args.depth_fill:
            bundles = build_runs(seq, Path(tmp) / "boxes")
            for name in args.segmenters:
                run = run_camera_motion(seq, bundles[name], cfg, name=name, window=args.window, depth_fill=fill,
                                        fill_edge=args.fill_edge)
                ev = evaluate(run, ref["poses"])
                rows.append(_fmt_row(f"`--segmenter {name}`", f"{fill:g}" if fill > 0 else "0 (labeler)", ev, run))
                logs.append((name, fill, run, ev))
    print(f"\nPLOT camera motion vs LiDAR ICP (vehicles removed) on {seq.name}, {len(seq)} frames, windows "
          f"{logs[0][2].windows}; DIS flow, LiDAR depth\n")
    print("| run | depth fill (px) | ATE chained (m) | RTE (m/frame) | RRE (deg/frame) | ATE per window (m) | "
          "RTE per window | RRE per window | travel est / ref (m) | frames registered | median inliers | "
          "visible bg tracks with depth | s/frame |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(r)
    print(f"\nreference: {t_ref:.2f} s/frame (clustering + ICP); vehicle boxes per frame: median "
          f"{np.median([len(b) for b in ref['boxes']]):.0f}")
    for name, fill, run, ev in logs:
        vis = np.concatenate(run.bg_visible)
        print(f"\n{name}, fill {fill:g}: background tracks per window {run.n_background}; visible fraction per frame "
              f"median {np.median(vis):.3f}; methods {[sorted(set(m)) for m in run.methods]}; seconds/frame "
              + ", ".join(f"{k} {v:.3f}" for k, v in run.seconds.items()))
        for line in run.log[:4]:
            print(f"  log: {line}")
        if len(run.log) > 4:
            print(f"  log: ... {len(run.log) - 4} more lines")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
