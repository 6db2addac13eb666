"""PLOT's camera motion on the real KITTI raw clip against a LiDAR ICP reference; prints markdown tables.

What runs (``--variants``):
    * ``labeler``: exactly what ``plot-train label --layout kitti-raw --backend flow [--boxes DIR]``
      computes: ``plot_train.plot.pipeline.run_perception`` (background queries sampled outside the
      object masks dilated by ``background_margin``, tracked through the window by the OpenCV DIS
      ``FlowTracker``; ``lidar`` depth = Velodyne scans projected into camera 2), then
      ``label_from_perception`` (its camera-motion stage: the tracks lifted with the depth, Umeyama in
      RANSAC per frame against the window's first frame), windows of ``PlotConfig.window`` (20, the
      paper's) chained by ``plot_train.plot.pipeline.window_link`` (one 2-frame background registration from
      a window's first frame to the previous window's last; a failed link chains with the identity);
    * ``stage:R`` (diagnosis): ``estimate_camera_motion`` called directly with the PlotConfig values
      the labeler passes, on the raw LiDAR depth (R = 0) or on depth where every empty pixel takes the
      nearest LiDAR depth within R px unless the depths around it disagree by more than ``--fill-edge``
      (:func:`fill_depth_nearest`), the links likewise.
Runs (``--runs``): ``none`` (no segmenter: background = the whole image, vehicles included),
``boxes`` (the ``boxes`` segmenter fed with the 2D boxes of the Velodyne vehicle clusters,
``write_lidar_boxes``, masks refined with the LiDAR depth), ``boxes+wholebox`` (diagnosis: the same
boxes with whole-box masks, so background queries avoid the whole boxes).

Reference: Open3D point-to-plane ICP between consecutive Velodyne scans with the vehicle clusters
removed (``lidar_reference_trajectory(seq, remove_vehicles=True)``), as camera-2 poses. Errors:
``trajectory_errors`` (ATE after an SE(3) alignment, mean per-frame relative translation / rotation
error) plus ``position_rmse`` (ATE with no alignment: a near-straight trajectory that runs backwards
can be rotated onto the reference by the SE(3) alignment), chained over the clip and per window
against the reference re-expressed in each window's first camera.

    .venv/bin/python tools/bench_real_motion.py ../shared/data/kitti_raw_clip
    .venv/bin/python tools/bench_real_motion.py ../shared/data/kitti_raw_clip --runs none boxes boxes+wholebox \\
        --variants labeler stage:0 stage:2 stage:3 stage:5
"""

from __future__ import annotations

import argparse
import re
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
class WholeBoxSegmenter:
    """Diagnosis wrapper: the inner segmenter's instances with each mask replaced by its whole box
    (``Instances.boxes``), so the labeler samples background queries outside the whole boxes, as a
    ``sample_background`` that excluded ``Instances.boxes`` would. ``name = "<inner>+wholebox"``."""

    def __init__(self, inner):
        self.inner = inner
        self.name = f"{getattr(inner, 'name', 'segmenter')}+wholebox"

    def segment(self, frame, prompts):
        from plot_train.perception.boxes import box_mask
        from plot_train.perception.protocols import Instances

        inst = self.inner.segment(frame, prompts)
        if len(inst) == 0 or inst.boxes is None:
            return inst
        masks = np.stack([box_mask(b, frame.width, frame.height) for b in inst.boxes])
        return Instances(masks=masks, classes=inst.classes, scores=inst.scores, boxes=inst.boxes,
                         source=["whole_box"] * len(inst))


@dataclass
class MotionRun:
    """Camera motion of one run over a sequence's windows.

    ``windows[k]``: (start, stop) positions; ``cam_to_ref[k]`` (T_k, 4, 4) camera t -> the window's
    first camera; ``links[k]``: (4, 4) window k's first camera -> window k-1's last camera (None for
    k = 0 or a failed link: identity used); ``poses`` (T, 4, 4) cam_t -> cam_0 of the chained
    sequence; ``bg_visible[k]`` (T_k,) fraction of the window's background tracks visible
    (forward-backward consistent) per frame; ``bg_with_depth[k]`` (T_k,) fraction of the visible ones
    whose pixel has a depth of its own in the raw depth map (``lift_tracks`` on the LiDAR depth). Seconds are wall-clock, per frame of the sequence.
    """

    name: str
    windows: list[tuple[int, int]]
    cam_to_ref: list[np.ndarray]
    links: list[np.ndarray | None]
    poses: np.ndarray
    n_points: list[np.ndarray]
    methods: list[list[str]]
    n_background: list[int]
    bg_visible: list[np.ndarray]
    bg_with_depth: list[np.ndarray]
    seconds: dict[str, float] = field(default_factory=dict)
    log: list[str] = field(default_factory=list)


@dataclass
class Perceived:
    """Perception of every window of a sequence (``run_perception`` outputs, with the decoded
    Windows), the perception bundle, and the perception of the 2-frame link windows (previous
    window's last frame, this window's first; None for window 0). Seconds wall-clock."""

    spans: list[tuple[int, int]]
    windows: list
    perceptions: list
    links: list
    perception: object
    K: np.ndarray
    seconds_perception: float
    seconds_links: float


def perceive(seq, perception, cfg, *, window: int | None = None, chain: bool = True) -> Perceived:
    """Run the labeler's perception over ``seq`` (a loaders FrameSequence) window by window.

    Mirrors ``plot-train label``: ``plot_train.plot.windows.sequence_spans(len(seq), size)`` windows and
    ``run_perception`` per window; with ``chain``, also the perception of the 2-frame window
    (previous window's last frame, this window's first) that ``plot_train.plot.pipeline.window_link``
    registers (object_points=1), for the "stage" mode of :func:`camera_motion`.
    """
    from plot_train.data.frames import Window
    from plot_train.plot.pipeline import run_perception
    from plot_train.plot.windows import sequence_spans

    size = int(window or cfg.window)
    spans = sequence_spans(len(seq), size)
    wins, wps, links = [], [], []
    t_perc = t_link = 0.0
    prev_last = None
    K = None
    for a, b in spans:
        win = seq.window(a, b)
        K = np.asarray(win.frames[0].K, float)
        t0 = time.perf_counter()
        wps.append(run_perception(win, perception, cfg))
        t_perc += time.perf_counter() - t0
        wins.append(win)
        if chain and prev_last is not None:
            t0 = time.perf_counter()
            links.append(run_perception(Window(seq.name, [prev_last, win.frames[0]]), perception,
                                        cfg.replace(object_points=1)))
            t_link += time.perf_counter() - t0
        else:
            links.append(None)
        prev_last = win.frames[-1]
    return Perceived(spans, wins, wps, links, perception, K, t_perc, t_link)


def _camera_motion(wp, K, cfg, depth_fill: float, fill_edge: float, visibility_threshold=None):
    """``background_camera_motion`` (the labeler's camera-motion stage) on precomputed perception with
    the PlotConfig's camera section, on the raw depth or on depth filled by :func:`fill_depth_nearest`
    (``depth_fill`` px)."""
    import dataclasses

    from plot_train.plot.pipeline import background_camera_motion

    depths = wp.depths
    if depth_fill > 0:
        depths = np.stack([fill_depth_nearest(d, depth_fill, fill_edge) for d in depths])
    camera = cfg.camera if visibility_threshold is None else \
        dataclasses.replace(cfg.camera, visibility_threshold=visibility_threshold)
    return background_camera_motion(wp.grounding, depths, K, camera, with_scale=cfg.with_scale, seed=cfg.seed)


_HELD = re.compile(r"frame (\d+) could not be registered")


def camera_motion(perceived: Perceived, cfg, *, name: str, mode: str = "labeler", depth_fill: float = 0.0,
                  fill_edge: float = 0.1) -> MotionRun:
    """Camera motion of each perceived window, chained into one trajectory.

    ``mode="labeler"``: exactly what ``plot-train label`` computes: ``label_from_perception`` (its
    camera-motion stage, with whatever depth handling the labeler has) and, between windows,
    ``plot_train.plot.pipeline.window_link`` (a failed link chains with the identity, as the command does).
    ``mode="stage"`` (diagnosis): ``estimate_camera_motion`` called directly on the raw LiDAR depth,
    or on depth filled by :func:`fill_depth_nearest` with ``depth_fill`` px, the links likewise.
    """
    from plot_train.plot.camera_motion import lift_tracks

    if mode not in ("labeler", "stage"):
        raise ValueError(f"mode must be 'labeler' or 'stage', got {mode!r}")
    K = perceived.K
    out = MotionRun(name, perceived.spans, [], [], np.zeros((0, 4, 4)), [], [], [], [], [])
    poses: list[np.ndarray] = []
    t_cm = t_geo = 0.0
    for k, wp in enumerate(perceived.perceptions):
        win = perceived.windows[k]
        T = len(win.frames)
        t0 = time.perf_counter()
        link = None
        if mode == "labeler":
            from plot_train.plot.pipeline import label_from_perception, window_link

            labels = label_from_perception(win, wp, cfg)
            cam = labels.cam_to_ref
            held = {int(m.group(1)) for line in labels.log for m in [_HELD.search(line)] if m}
            methods = ["reference"] + ["held" if t in held else "registered" for t in range(1, T)]
            n_pts = np.full(T, np.nan)
            log = labels.log[1:]
            t_cm += float(labels.stats.get("seconds_camera_motion", 0.0))
            if k > 0:
                link = window_link(perceived.windows[k - 1].frames[-1], win.frames[0], perceived.perception, cfg)
        else:
            cm = _camera_motion(wp, K, cfg, depth_fill, fill_edge)
            cam, methods, n_pts, log = cm.cam_to_ref, list(cm.method), cm.n_points, cm.log
            if perceived.links[k] is not None:
                lcm = _camera_motion(perceived.links[k], K, cfg, depth_fill, fill_edge, visibility_threshold=0.0)
                link = lcm.cam_to_ref[1] if lcm.ok[1] else None
        t_geo += time.perf_counter() - t0
        if k > 0 and link is None:
            out.log.append(f"window {k}: link to window {k - 1} failed; identity used")
        g = wp.grounding
        vis = g.tracks.visibility[:, g.background]
        _, z = lift_tracks(g.tracks.tracks[:, g.background], vis, wp.depths, K)
        out.cam_to_ref.append(cam)
        out.links.append(link)
        out.n_points.append(n_pts)
        out.methods.append(methods)
        out.n_background.append(int(len(g.background)))
        out.bg_visible.append(vis.mean(1) if vis.size else np.zeros(T))
        out.bg_with_depth.append((z > 0).sum(1) / np.maximum(vis.sum(1), 1))
        out.log.extend(f"window {k}: {line}" for line in log)
        base = (poses[-1] @ (link if link is not None else np.eye(4))) if poses else np.eye(4)
        poses.extend(base @ c for c in cam)
    out.poses = np.stack(poses)
    n = len(out.poses)
    out.seconds = {"perception_per_frame": perceived.seconds_perception / n,
                   "geometry_and_links_per_frame": t_geo / n}
    if mode == "labeler":
        out.seconds["camera_motion_stage_per_frame"] = t_cm / n
    else:
        out.seconds["link_perception_per_frame"] = perceived.seconds_links / n
    out.seconds["total_per_frame"] = (perceived.seconds_perception + t_geo
                                      + (0.0 if mode == "labeler" else perceived.seconds_links)) / n
    return out


def per_window_reference(ref_poses: np.ndarray, span: tuple[int, int]) -> np.ndarray:
    """The reference cam_t -> cam_0 poses of positions [a, b) re-expressed as cam_t -> cam_a."""
    a, b = span
    return np.einsum("ij,tjk->tik", np.linalg.inv(ref_poses[a]), ref_poses[a:b])


def position_rmse(poses_est: np.ndarray, poses_ref: np.ndarray) -> float:
    """RMSE (m) of camera positions with no alignment: both trajectories start at the same camera
    (cam_0 = identity), so none is needed, and unlike an SE(3)-aligned ATE it cannot hide a
    trajectory that runs backwards along a straight line (a 180 degree rotation aligns that)."""
    d = np.asarray(poses_est)[:, :3, 3] - np.asarray(poses_ref)[:, :3, 3]
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))


def evaluate(run: MotionRun, ref_poses: np.ndarray) -> dict:
    """Errors of ``run`` against the reference (T, 4, 4) cam_t -> cam_0: chained over the whole
    sequence ("chained") and window by window against the reference in each window's first camera
    ("window_mean": mean over windows). ``ate_m`` / ``rte_m`` / ``rre_deg`` are
    ``trajectory_errors``'; ``ate0_m`` is :func:`position_rmse` (no alignment); ``travel_*`` the
    signed forward (camera z) displacement of the last frame."""
    from plot_train.data.loaders.lidar_odometry import trajectory_errors

    chained = {**trajectory_errors(run.poses, ref_poses), "ate0_m": position_rmse(run.poses, ref_poses)}
    per = []
    for c, s in zip(run.cam_to_ref, run.windows):
        ref_w = per_window_reference(ref_poses, s)
        per.append({**trajectory_errors(c, ref_w), "ate0_m": position_rmse(c, ref_w)})
    registered = np.concatenate([np.array([m != "held" for m in ms]) for ms in run.methods])
    inl = np.concatenate([n[1:] for n in run.n_points])
    return {
        "chained": chained,
        "per_window": per,
        "window_mean": {k: float(np.mean([p[k] for p in per])) for k in ("ate_m", "ate0_m", "rte_m", "rre_deg")},
        "travel_est_m": float(run.poses[-1][2, 3]),
        "travel_ref_m": float(ref_poses[-1][2, 3]),
        "registered_fraction": float(registered.mean()),
        "median_inliers": float(np.nanmedian(inl)) if inl.size and np.isfinite(inl).any() else float("nan"),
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


def build_perceptions(seq, boxes_dir: str | Path, names=("none", "boxes"), share_tracker: bool = False) -> dict:
    """Perception bundles by run name (LiDAR depth, DIS flow): ``none`` (no segmenter), ``boxes``
    (the boxes segmenter on ``boxes_dir``, masks refined with the LiDAR depth) and ``boxes+wholebox``
    (the same boxes, whole-box masks: :class:`WholeBoxSegmenter`).

    ``share_tracker``: one FlowTracker for all, so later runs reuse the cached flows of a window
    (fast tests; their tracking time is then not measured).
    """
    from plot_train.perception.protocols import Perception
    from plot_train.perception.registry import build_perception

    out = {}
    tracker = None
    for name in names:
        seg = "none" if name == "none" else "boxes"
        opts = None if seg == "none" else {"boxes": str(boxes_dir)}
        p = build_perception(segmenter=seg, depth="lidar", tracker="flow", sequences=[seq], segmenter_options=opts)
        if name == "boxes+wholebox":
            p = Perception(segmenter=WholeBoxSegmenter(p.segmenter), depth=p.depth, tracker=p.tracker)
        elif name not in ("none", "boxes"):
            raise ValueError(f"unknown run {name!r}; known: none, boxes, boxes+wholebox")
        if share_tracker:
            tracker = tracker or p.tracker
            p = Perception(segmenter=p.segmenter, depth=p.depth, tracker=tracker)
        out[name] = p
    return out


# ---------------------------------------------------------------------------------- main
RUN_LABELS = {"none": "`--segmenter none`", "boxes": "`--segmenter boxes`",
              "boxes+wholebox": "`--segmenter boxes`, background outside whole boxes*"}


def parse_variant(text: str) -> tuple[str, float]:
    """``labeler`` -> ("labeler", 0); ``stage:R`` -> ("stage", R px of depth fill, 0 = raw depth)."""
    if text == "labeler":
        return "labeler", 0.0
    if text.startswith("stage:"):
        try:
            return "stage", float(text.split(":", 1)[1])
        except ValueError:
            pass
    raise argparse.ArgumentTypeError(f"variant {text!r}: expected 'labeler' or 'stage:R' (R px, 0 = raw depth)")


def _variant_label(mode: str, fill: float) -> str:
    if mode == "labeler":
        return "labeler as it is"
    return "stage, raw LiDAR depth*" if fill <= 0 else f"stage, nearest depth <= {fill:g} px*"


def _fmt_row(name, mode, fill, ev, run):
    c, w = ev["chained"], ev["window_mean"]
    inl = "-" if not np.isfinite(ev["median_inliers"]) else f"{ev['median_inliers']:.0f}"
    return (f"| {RUN_LABELS[name]} | {_variant_label(mode, fill)} | {c['ate_m']:.3f} | {c['ate0_m']:.3f} | "
            f"{c['rte_m']:.3f} | {c['rre_deg']:.3f} | {w['ate_m']:.3f} | {w['ate0_m']:.3f} | {w['rte_m']:.3f} | "
            f"{w['rre_deg']:.3f} | {ev['travel_est_m']:+.2f} / {ev['travel_ref_m']:+.2f} | "
            f"{ev['registered_fraction']:.2f} | {inl} | {ev['bg_with_depth']:.3f} | "
            f"{run.seconds['total_per_frame']:.2f} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("clip", help="KITTI raw DATE folder or drive (e.g. ../shared/data/kitti_raw_clip)")
    ap.add_argument("--frames", type=int, default=None, help="use the first N frames (default all)")
    ap.add_argument("--window", type=int, default=None, help="frames per window (default PlotConfig.window, 20)")
    ap.add_argument("--runs", nargs="+", default=["none", "boxes"], choices=list(RUN_LABELS),
                    help="boxes+wholebox: diagnosis, background sampled outside the whole boxes")
    ap.add_argument("--variants", nargs="+", type=parse_variant, default=[("labeler", 0.0)],
                    help="labeler (what plot-train label computes) and/or stage:R (diagnosis: the camera-motion "
                         "function on LiDAR depth filled to R px, 0 = raw)")
    ap.add_argument("--fill-edge", type=float, default=0.1, help="relative depth spread that blocks the fill")
    ap.add_argument("--seed", type=int, default=0, help="PlotConfig.seed (query sampling, RANSAC)")
    ap.add_argument("--threads", type=int, default=1, help="cv2.setNumThreads (default 1)")
    args = ap.parse_args()

    import cv2

    from plot_train.data.loaders.lidar_odometry import lidar_reference_trajectory, write_lidar_boxes
    from plot_train.plot.config import PlotConfig

    cv2.setNumThreads(args.threads)
    seq = load_clip(args.clip, args.frames)
    cfg = PlotConfig(seed=args.seed)
    t0 = time.perf_counter()
    ref = lidar_reference_trajectory(seq, remove_vehicles=True)
    t_ref = (time.perf_counter() - t0) / len(seq)
    rows, runs = [], []
    with tempfile.TemporaryDirectory() as tmp:
        write_lidar_boxes(ref, seq, Path(tmp) / "boxes")
        bundles = build_perceptions(seq, Path(tmp) / "boxes", names=args.runs)
        for name in args.runs:
            # each run has its own FlowTracker, so every run's seconds include its own flow
            perceived = perceive(seq, bundles[name], cfg, window=args.window)
            for mode, fill in args.variants:
                run = camera_motion(perceived, cfg, name=name, mode=mode, depth_fill=fill, fill_edge=args.fill_edge)
                ev = evaluate(run, ref["poses"])
                rows.append(_fmt_row(name, mode, fill, ev, run))
                runs.append((name, mode, fill, run, ev))
    print(f"\nPLOT camera motion vs LiDAR point-to-plane ICP (vehicles removed) on {seq.name}, {len(seq)} frames, "
          f"windows {runs[0][3].windows}; DIS flow tracker, LiDAR depth, PlotConfig defaults, seed {args.seed}\n")
    print("| run | camera motion | ATE (m) | ATE unaligned (m) | RTE (m/frame) | RRE (deg/frame) | "
          "per-window ATE | per-window ATE unaligned | per-window RTE | per-window RRE | forward travel est / ref (m) "
          "| frames registered | median inliers | visible bg tracks with a LiDAR sample | s/frame |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(r)
    print("\n`*` = diagnosis, not what the labeler does (see the module docstring).")
    print(f"\nreference: {t_ref:.2f} s/frame (ground RANSAC + DBSCAN clusters + ICP); vehicle boxes per frame: "
          f"median {np.median([len(b) for b in ref['boxes']]):.0f}; mean ICP fitness {np.mean(ref['fitness']):.3f}")
    for name, mode, fill, run, ev in runs:
        vis = np.concatenate(run.bg_visible)
        print(f"\n{name}, {_variant_label(mode, fill)}: background queries per window {run.n_background}; visible "
              f"fraction per frame: median {np.median(vis):.3f}; links {['ok' if x is not None else '-' for x in run.links]}"
              "; s/frame " + ", ".join(f"{k} {v:.3f}" for k, v in run.seconds.items()))
        print("  per-window errors: " + "; ".join(
            f"ATE {p['ate_m']:.3f} / unaligned {p['ate0_m']:.3f} / RTE {p['rte_m']:.3f} / RRE {p['rre_deg']:.3f}"
            for p in ev["per_window"]))
        for line in run.log[:3]:
            print(f"  log: {line}")
        if len(run.log) > 3:
            print(f"  log: ... {len(run.log) - 3} more lines")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
