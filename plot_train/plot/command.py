"""``plot-train label``: run PLOT over a dataset's windows and write KITTI pseudo-labels.

    plot-train label --data DIR --layout {synthetic,kitti-object,kitti-raw,kitti-tracking,video}
                     --backend {sim,flow} [--preset default] --out DIR [--frames N]
                     [--shard i/N] [--config FILE] [--pictures] [--limit K]

Outputs (label files mirror the input's ground truth so ``plot-train evaluate`` pairs them):
    synthetic (raw layout):  OUT/sequences/SSSS/label_2/FFFFFF.txt   one KITTI label file per frame
                             OUT/sequences/SSSS/label_02.txt          the same labels with track ids
                                                                      (KITTI tracking format, as the GT)
                             OUT/sequences/SSSS/poses.txt             cam_t -> cam of the sequence's frame 0
    kitti-raw / -tracking / video:  OUT/SSSS/label_2/..., OUT/label_02/SSSS.txt, OUT/poses/SSSS.txt
    kitti-object (and synthetic with --layout kitti-object): OUT/training/label_2/NNNNNN.txt, the
                             keyframe's labels of a keyframe-centred window of --frames frames
    every label file has a JSON sidecar (same stem): track ids, motion state, flags, scores, provenance.
    OUT/windows/<name>.json  the finished-window marker (written last, atomically): a killed run
                             never redoes or loses a finished window.
    --pictures: OUT/pictures/<window>_bev.png, <window>_frame.png, OUT/clouds/<window>_<track>.ply

Windows: --frames (default the config's 20) non-overlapping frames per window on sequences;
poses of later windows are chained to the sequence's first camera by one extra 2-frame camera
registration between consecutive windows (its last frame -> the next window's first).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

LAYOUTS = ("synthetic", "kitti-object", "kitti-raw", "kitti-tracking", "video")
BACKENDS = ("sim", "flow")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``plot-train label`` (cheap: no heavy imports)."""
    parser.add_argument("--data", required=True, help="dataset folder (synthetic world, KITTI root, video)")
    parser.add_argument("--layout", required=True, choices=LAYOUTS)
    parser.add_argument("--backend", default="sim", choices=BACKENDS,
                        help="sim: simulated models (synthetic world only); flow: OpenCV DIS tracker "
                             "(with sim segmenter + depth on synthetic data, LiDAR depth and KITTI boxes on real data)")
    parser.add_argument("--preset", default="default", help="sim perception preset (default: default)")
    parser.add_argument("--plot-preset", default="default", help="PLOT config preset (default, no_gom, no_fusion, sim3)")
    parser.add_argument("--config", default=None, help="YAML file of PlotConfig keys (overrides the preset)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--frames", type=int, default=None, help="frames per window (default: config window, 20)")
    parser.add_argument("--shard", default="0/1", help="i/N: label every N-th window starting at i (default 0/1)")
    parser.add_argument("--limit", type=int, default=None, help="at most this many windows (after sharding)")
    parser.add_argument("--seed", type=int, default=0, help="perception seed (sim backends)")
    parser.add_argument("--pictures", action="store_true", help="BEV and frame pictures, PLY clouds per window")
    parser.add_argument("--boxes", default=None, help="real data with --backend flow: folder of KITTI-style 2D "
                        "detections per frame (label_2 files) for the boxes segmenter")


def _parse_shard(text: str) -> tuple[int, int]:
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise SystemExit(f"plot-train label: --shard {text!r}: expected i/N, e.g. 0/4") from None
    if n < 1 or not 0 <= i < n:
        raise SystemExit(f"plot-train label: --shard {text!r}: need 0 <= i < N")
    return i, n


# ---------------------------------------------------------------------------------- jobs
class _Job:
    """One window to label: where its labels go. ``kind`` is 'sequence' or 'keyframe'."""

    def __init__(self, name, kind, sequence, load, label_dir, frame_names, seq_index=0, keyframe=None):
        self.name, self.kind, self.sequence, self.load = name, kind, sequence, load
        self.label_dir, self.frame_names, self.seq_index, self.keyframe = label_dir, frame_names, seq_index, keyframe


def _synthetic_jobs(args, size, out: Path):
    from plot_train.data.synthetic.loader import keyframe_window, list_sequences, load_truth, object_mapping

    root = Path(args.data)
    jobs = []
    if args.layout == "kitti-object":
        mapping = object_mapping(root)
        for i in range(len(mapping)):
            jobs.append(_Job(f"object_{i:06d}", "keyframe", "object",
                             (lambda i=i: keyframe_window(root, i, size)), out / "training" / "label_2",
                             [f"{i:06d}"]))
        return jobs
    for s in list_sequences(root):
        n = load_truth(root, s).frames
        for wi, (a, b) in enumerate(_spans(n, size)):
            jobs.append(_Job(f"{s}_{a:06d}", "sequence", s, (lambda s=s, a=a, b=b: _synthetic_window(root, s, a, b)),
                             out / "sequences" / s / "label_2", [f"{t:06d}" for t in range(a, b)], wi))
    return jobs


def _synthetic_window(root, s, a, b):
    from plot_train.data.frames import Window
    from plot_train.data.synthetic.loader import load_synthetic_sequence

    frames, _ = load_synthetic_sequence(root, s, list(range(a, b)))
    return Window(s, frames)


def _spans(n, size):
    from plot_train.data.loaders.windows import window_spans

    return window_spans(n, size, min_last=min(5, size))


def _real_jobs(args, size, out: Path):
    from plot_train.data.loaders import open_sequences

    jobs = []
    seqs = open_sequences(args.layout, args.data)
    for seq in seqs:
        for wi, (a, b) in enumerate(_spans(len(seq), size)):
            ids = seq.frame_ids[a:b]
            jobs.append(_Job(f"{seq.name}_{ids[0]:06d}", "sequence", seq.name,
                             (lambda seq=seq, a=a, b=b: seq.window(a, b)), out / seq.name / "label_2",
                             [f"{t:06d}" for t in ids], wi))
    return jobs, seqs


def _perception(args, seqs):
    from plot_train.perception.registry import build_perception

    synthetic = args.layout == "synthetic" or (Path(args.data) / "world.json").is_file()
    if synthetic:
        world = Path(args.data)
        if args.backend == "sim":
            from plot_train.perception.sim import sim_perception

            return sim_perception(world, args.preset, args.seed)
        from plot_train.perception.flow import FlowTracker
        from plot_train.perception.protocols import Perception
        from plot_train.perception.sim import SimDepth, SimSegmenter

        return Perception(SimSegmenter(world, args.preset, args.seed), SimDepth(world, args.preset, args.seed),
                          FlowTracker())
    if args.backend == "sim":
        raise SystemExit("plot-train label: --backend sim needs a synthetic world (--data with world.json)")
    seg_opts = {"boxes": args.boxes} if args.boxes else None
    return build_perception(segmenter="boxes" if args.boxes else "none", depth="lidar", tracker="flow",
                            segmenter_options=seg_opts, sequences=seqs)


# ---------------------------------------------------------------------------------- writing
def _write_window(job: _Job, labels, out: Path, provenance: dict) -> dict:
    from plot_train.data.kitti.labels import write_label_file
    from plot_train.data.kitti.sidecar import write_sidecar

    frames = range(len(labels.frame_ids)) if job.kind == "sequence" else [labels_keyframe(labels, job)]
    written = 0
    for name, t in zip(job.frame_names, frames):
        path = job.label_dir / f"{name}.txt"
        objs = labels.objects[t]
        write_label_file(path, objs)
        write_sidecar(path, {
            "track_ids": labels.track_ids[t], "motion": labels.motion[t], "flags": labels.flags[t],
            "scores": [o.score for o in objs], "window": job.name, "frame_in_window": int(t),
            "provenance": provenance,
        })
        written += len(objs)
    return {"objects": written}


def labels_keyframe(labels, job) -> int:
    return int(job.keyframe if job.keyframe is not None else 0)


def _marker(out: Path, job: _Job) -> Path:
    return out / "windows" / f"{job.name}.json"


def _assemble_sequence(out: Path, seq: str, jobs: list[_Job], layout_synthetic: bool) -> None:
    """poses.txt and the tracking-format label file of one sequence from its finished windows (prefix)."""
    import numpy as np

    from plot_train.data.kitti.labels import read_label_file
    from plot_train.data.kitti.poses import write_poses
    from plot_train.data.kitti.sidecar import read_sidecar
    from plot_train.data.kitti.tracking import write_tracking_labels

    mine = sorted((j for j in jobs if j.sequence == seq and j.kind == "sequence"), key=lambda j: j.seq_index)
    poses, lines = [], []
    T_prev_last = np.eye(4)  # first camera of the sequence <- last camera of the previous window
    id_offset = 0
    for j in mine:
        m = _marker(out, j)
        if not m.is_file():
            break  # only a contiguous prefix of windows can be chained to the first camera
        info = json.loads(m.read_text())
        cam = np.array(info["cam_to_ref"])
        link = np.array(info["link_to_previous"]) if info.get("link_to_previous") is not None else np.eye(4)
        base = T_prev_last @ link if poses else np.eye(4)
        for t, name in enumerate(j.frame_names):
            poses.append(base @ cam[t])
            path = j.label_dir / f"{name}.txt"
            objs = read_label_file(path) if path.is_file() else []
            side = read_sidecar(path) or {}
            for o, tid in zip(objs, side.get("track_ids", [])):
                lines.append((int(name), tid + id_offset, o))
        T_prev_last = poses[-1]
        id_offset += int(info.get("n_tracks", 0)) + 1
    if not poses:
        return
    if layout_synthetic:
        pose_path, track_path = out / "sequences" / seq / "poses.txt", out / "sequences" / seq / "label_02.txt"
    else:
        pose_path, track_path = out / "poses" / f"{seq}.txt", out / "label_02" / f"{seq}.txt"
    write_poses(pose_path, np.array(poses))
    by_frame: dict[int, list] = {}
    for f, tid, o in lines:
        by_frame.setdefault(f, []).append((tid, o))
    write_tracking_labels(track_path, by_frame)


def _link(prev_last, first, perception, cfg):
    """cam(first of this window) -> cam(last of previous window) by a 2-frame camera registration."""
    from plot_train.data.frames import Window
    from plot_train.plot.camera_motion import estimate_camera_motion
    from plot_train.plot.pipeline import run_perception

    wp = run_perception(Window(first.key[0], [prev_last, first]), perception, cfg.replace(object_points=1))
    g = wp.grounding
    cm = estimate_camera_motion(g.tracks.tracks[:, g.background], g.tracks.visibility[:, g.background], wp.depths,
                                first.K, visibility_threshold=0.0, max_depth=cfg.background_max_depth,
                                with_scale=cfg.with_scale, threshold=cfg.camera_ransac_threshold,
                                iterations=cfg.camera_ransac_iterations, min_common=cfg.camera_min_common,
                                seed=cfg.seed)
    return cm.cam_to_ref[1] if cm.ok[1] else None


# ---------------------------------------------------------------------------------- run
def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from plot_train.data.atomic import atomic_write_json
    from plot_train.plot.config import PlotConfig, preset
    from plot_train.plot.pipeline import label_window

    cfg = preset(args.plot_preset)
    if args.config:
        cfg = PlotConfig.from_dict({**cfg.to_dict(), **_yaml(args.config)}, source=args.config)
    size = int(args.frames or cfg.window)
    if size < 1:
        raise SystemExit("plot-train label: --frames must be >= 1")
    shard_i, shard_n = _parse_shard(args.shard)
    out = Path(args.out)
    data = Path(args.data)
    if not data.exists():
        raise SystemExit(f"plot-train label: --data {data} does not exist")
    synthetic = args.layout == "synthetic" or (data / "world.json").is_file()
    seqs = None
    if synthetic:
        jobs = _synthetic_jobs(args, size, out)
    elif args.layout == "kitti-object":
        raise SystemExit("plot-train label: --layout kitti-object on real KITTI needs the raw drives; "
                         "use plot_train.data.loaders.kitti_object.KittiObjectAdjacent (not wired here yet)")
    else:
        jobs, seqs = _real_jobs(args, size, out)
    mine = [j for k, j in enumerate(jobs) if k % shard_n == shard_i]
    if args.limit is not None:
        mine = mine[: args.limit]
    perception = _perception(args, seqs)
    provenance = {"perception": perception.identity(), "plot_config": cfg.to_dict(), "layout": args.layout,
                  "data": str(data)}
    todo = [j for j in mine if not _marker(out, j).is_file()]
    summary = {"windows": 0, "skipped_done": len(mine) - len(todo), "frames": 0, "objects": 0, "seconds": 0.0,
               "failed": 0}
    reasons: dict[str, int] = {}
    prev_last: dict[str, object] = {}
    bar = tqdm(todo, desc="plot-train label", unit="window", file=sys.stderr)
    for job in bar:
        t0 = time.perf_counter()
        try:
            window = job.load()
            if job.kind == "keyframe":
                job.keyframe = window.keyframe
            labels = label_window(window, perception, cfg, return_clouds=args.pictures)
            info = _write_window(job, labels, out, provenance)
            link = None
            if job.kind == "sequence" and job.seq_index > 0:
                prev = _previous_last_frame(jobs, job, prev_last)
                if prev is not None:
                    link = _link(prev, window.frames[0], perception, cfg)
            if window.frames:
                prev_last[job.name] = window.frames[-1]
            if args.pictures:
                _pictures(out, job, window, labels)
            for line in labels.log[1:]:
                key = line.split(":")[0][:60]
                reasons[key] = reasons.get(key, 0) + 1
            atomic_write_json(_marker(out, job), {
                "window": job.name, "frames": job.frame_names, "cam_to_ref": labels.cam_to_ref,
                "link_to_previous": link, "n_tracks": len(labels.tracks), "log": labels.log,
                "stats": labels.stats, "objects": info["objects"]})
            summary["windows"] += 1
            summary["frames"] += len(window.frames)
            summary["objects"] += info["objects"]
        except Exception as exc:  # one bad window must not lose the others
            summary["failed"] += 1
            key = f"error {type(exc).__name__}"
            reasons[key] = reasons.get(key, 0) + 1
            print(f"plot-train label: window {job.name} failed: {exc}", file=sys.stderr)
        summary["seconds"] += time.perf_counter() - t0
    for seq in sorted({j.sequence for j in mine if j.kind == "sequence"}):
        _assemble_sequence(out, seq, jobs, synthetic)
    _print_summary(summary, reasons)
    return 0 if summary["failed"] == 0 else 1


def _previous_last_frame(jobs, job, cache):
    for j in jobs:
        if j.sequence == job.sequence and j.kind == "sequence" and j.seq_index == job.seq_index - 1:
            if j.name in cache:
                return cache[j.name]
            w = j.load()
            return w.frames[-1] if w.frames else None
    return None


def _yaml(path):
    import yaml

    p = Path(path)
    if not p.is_file():
        raise SystemExit(f"plot-train label: --config {p} does not exist")
    data = yaml.safe_load(p.read_text()) or {}
    if isinstance(data, dict) and set(data) <= {"plot", "perception"} and "plot" in data:
        data = data["plot"]
    if not isinstance(data, dict):
        raise SystemExit(f"plot-train label: {p}: expected a mapping of PlotConfig keys")
    return data


def _pictures(out, job, window, labels):
    from plot_train.plot.viz import draw_boxes_on_frame, save_bev, save_clouds_ply

    save_bev(out / "pictures" / f"{job.name}_bev.png", labels)
    t = labels_keyframe(labels, job) if job.kind == "keyframe" else len(window.frames) // 2
    draw_boxes_on_frame(out / "pictures" / f"{job.name}_frame{t:02d}.png", window.frames[t], labels.objects[t],
                        labels.track_ids[t])
    save_clouds_ply(out / "clouds", job.name, labels)


def _print_summary(s, reasons):
    spf = s["seconds"] / max(1, s["frames"])
    rows = [("windows labeled", s["windows"]), ("windows already done (skipped)", s["skipped_done"]),
            ("windows failed", s["failed"]), ("frames", s["frames"]), ("objects (boxes)", s["objects"]),
            ("seconds / frame", f"{spf:.3f}")]
    print("\n| plot-train label | |\n|---|---|")
    for k, v in rows:
        print(f"| {k} | {v} |")
    if reasons:
        print("\n| logged reason | windows |\n|---|---|")
        for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]):
            print(f"| {k} | {v} |")
