"""``plot-train label``: run PLOT over a dataset's windows and write KITTI pseudo-labels.

    plot-train label --data DIR --layout {synthetic,kitti-object,kitti-raw,kitti-tracking,kitti360,video}
                     --out DIR [--backend sim|flow] [--segmenter S --depth D --tracker T --weights DIR]
                     [--boxes PATH [--boxes-format kitti|mot] [--boxes-class Car]] [--config FILE]
                     [--frames N] [--shard i/N] [--pictures] [--limit K] [--rerun FILE.rrd]

Backends: see plot_train/plot/command_backends.py for the precedence of --segmenter / --depth /
--tracker, the --backend shorthand (sim: all sim; flow: sim segmenter + depth and the flow tracker on a
synthetic world, boxes (with --boxes, else none) + lidar + flow on real data) and --config's
``perception:`` section. ``--segmenter none`` runs camera motion and tracking only.

Outputs (label files mirror the input's ground truth so ``plot-train evaluate`` pairs them):
    synthetic (raw layout):  OUT/sequences/SSSS/label_2/FFFFFF.txt   one KITTI label file per frame
                             OUT/sequences/SSSS/label_02.txt          the same labels with track ids
                                                                      (KITTI tracking format, as the GT)
                             OUT/sequences/SSSS/poses.txt             cam_t -> cam of the sequence's frame 0
    kitti-raw / -tracking / kitti360 / video:  OUT/SSSS/label_2/..., OUT/label_02/SSSS.txt, OUT/poses/SSSS.txt
    kitti-object (real KITTI with --raw/--mapping, or a synthetic world): OUT/training/label_2/NNNNNN.txt,
                             the keyframe's labels of a keyframe-centred window of --frames raw frames
    every label file has a JSON sidecar (same stem): track ids, motion state, flags, scores, provenance.
    --segmenter none:        the label files are written empty (so evaluation pairs every frame), with
                             poses.txt as above, and OUT/tracks/<window>.npz holding the point tracks
                             (tracks T x N x 2 (x, y) px, visibility T x N, queries N x 3 (t, x, y), frame_ids).
    OUT/windows/<name>.json  the finished-window marker (written last, atomically): a killed run
                             never redoes or loses a finished window.
    OUT/report.md            configuration, backends, intrinsics, the closing summary table, timings.
    --pictures: OUT/pictures/<window>_bev.png, <window>_frame.png, OUT/clouds/<window>_<track>.ply
    --rerun FILE.rrd: a Rerun recording of the windows this run labels (plot_train/plot/rerun_recording.py)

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

from plot_train.plot.command_layouts import Job as _Job

LAYOUTS = ("synthetic", "kitti-object", "kitti-raw", "kitti-tracking", "kitti360", "video")
BACKENDS = ("sim", "flow")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``plot-train label`` (cheap: no heavy imports)."""
    from plot_train.perception.registry import add_perception_arguments

    parser.add_argument("--data", required=True, help="dataset folder (synthetic world, KITTI root, video file "
                                                      "or frame folder)")
    parser.add_argument("--layout", required=True, choices=LAYOUTS)
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--backend", default=None, choices=BACKENDS,
                        help="shorthand: sim = sim segmenter+depth+tracker (synthetic world); flow = OpenCV DIS "
                             "tracker with sim segmenter+depth on a synthetic world, boxes (--boxes) or none + "
                             "lidar depth on real data. Default: sim on a synthetic world, flow elsewhere; "
                             "--segmenter/--depth/--tracker override it per part")
    add_perception_arguments(parser)
    g = parser.add_argument_group("given 2D boxes (--segmenter boxes)")
    g.add_argument("--boxes", default=None, metavar="PATH",
                   help="folder of per-frame KITTI label_2 files (stem = frame index; a sub-folder per "
                        "sequence is used when present) or a MOT det.txt; implies --segmenter boxes")
    g.add_argument("--boxes-format", default="auto", choices=("auto", "kitti", "mot"),
                   help="auto (default): a file is MOT det.txt, a folder KITTI label files")
    g.add_argument("--boxes-class", default=None, help="class of MOT detections (default Car)")
    parser.add_argument("--preset", default="default", help="sim perception preset (sim backends; default: default)")
    parser.add_argument("--seed", type=int, default=0, help="perception seed (sim backends)")
    parser.add_argument("--plot-preset", default="default", help="PLOT config preset (default, no_gom, no_fusion, sim3, shape_cue)")
    parser.add_argument("--config", default=None,
                        help="YAML: PlotConfig keys, or sections plot: (PlotConfig) and perception: "
                             "(backends, as configs/kitti_plot.yaml); command-line flags override it")
    parser.add_argument("--frames", type=int, default=None, help="frames per window (default: config window, 20)")
    parser.add_argument("--shard", default="0/1", help="i/N: label every N-th window starting at i (default 0/1)")
    parser.add_argument("--limit", type=int, default=None, help="at most this many windows (after sharding)")
    parser.add_argument("--pictures", action="store_true", help="BEV and frame pictures, PLY clouds per window")
    parser.add_argument("--rerun", default=None, metavar="FILE.rrd", help="also write a Rerun recording of the "
                        "labeled windows (extra viz; open it with: rerun FILE.rrd)")
    d = parser.add_argument_group("layouts")
    d.add_argument("--sequences", nargs="+", default=None, metavar="NAME",
                   help="kitti-raw / kitti-tracking / kitti360: only these sequences (drive names, 0000, ...)")
    d.add_argument("--split", default=None, help="kitti-tracking split folder (training); kitti360: test = 0010")
    d.add_argument("--raw", default=None, metavar="DIR",
                   help="kitti-object: KITTI raw root (DATE/DRIVE/image_02/data); default DATA/raw")
    d.add_argument("--mapping", default=None, metavar="DIR",
                   help="kitti-object: devkit mapping folder (train_mapping.txt, train_rand.txt); default "
                        "DATA/devkit/mapping or DATA/mapping")
    d.add_argument("--image-set", default=None, metavar="NAME",
                   help="kitti-object: label the frames of ImageSets/NAME.txt (default: training/image_2, else all)")
    d.add_argument("--intrinsics", type=float, nargs=4, default=None, metavar=("FX", "FY", "CX", "CY"),
                   help="video: camera intrinsics in pixels")
    d.add_argument("--k-file", default=None, help="video: text file with K (9 numbers, fx fy cx cy, or a P2: line)")
    d.add_argument("--fps", type=float, default=None, help="video: frame rate for timestamps (default: the file's, 10)")


def _parse_shard(text: str) -> tuple[int, int]:
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise SystemExit(f"plot-train label: --shard {text!r}: expected i/N, e.g. 0/4") from None
    if n < 1 or not 0 <= i < n:
        raise SystemExit(f"plot-train label: --shard {text!r}: need 0 <= i < N")
    return i, n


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
    from plot_train.plot.pipeline import depths_for_tracks, run_perception

    wp = run_perception(Window(first.key[0], [prev_last, first]), perception, cfg.replace(object_points=1))
    g = wp.grounding
    cm = estimate_camera_motion(g.tracks.tracks[:, g.background], g.tracks.visibility[:, g.background],
                                depths_for_tracks(wp.depths),
                                first.K, visibility_threshold=0.0, max_depth=cfg.background_max_depth,
                                with_scale=cfg.with_scale, threshold=cfg.camera_ransac_threshold,
                                iterations=cfg.camera_ransac_iterations, min_common=cfg.camera_min_common,
                                seed=cfg.seed)
    return cm.cam_to_ref[1] if cm.ok[1] else None


# ---------------------------------------------------------------------------------- run
def _plan(args, cfg, size: int, out: Path, data: Path, perception_section: dict | None):
    """(jobs, synthetic, build_perception kwargs, sequences for lidar, real sequences, source) of a run."""
    from plot_train.plot import command_layouts as L
    from plot_train.plot.command_backends import find_world, resolve_perception

    synthetic = args.layout == "synthetic" or (data / "world.json").is_file()
    world = find_world(args)
    kw = resolve_perception(args, perception_section, synthetic=synthetic, layout=args.layout, world=world)
    seqs, lidar_seqs = None, None
    if synthetic:
        jobs = L.synthetic_jobs(args, size, out)
    elif args.layout == "kitti-object":
        source = L.kitti_object_source(args, size)
        jobs = L.kitti_object_jobs(source, L.object_indices(args, len(source.mapping)), out)
        if kw["depth"] == "lidar":
            # only the drives this shard reads are indexed (each a directory listing)
            lidar_seqs = L.object_drives(source, [int(j.frame_names[0]) for j in _shard(jobs, args)])
    else:
        seqs = L.open_real_sequences(args)
        jobs = L.sequence_jobs(seqs, size, out)
        lidar_seqs = seqs
    return jobs, synthetic, kw, lidar_seqs, seqs, world


def _shard(jobs, args):
    shard_i, shard_n = _parse_shard(args.shard)
    mine = [j for k, j in enumerate(jobs) if k % shard_n == shard_i]
    return mine if args.limit is None else mine[: args.limit]


def load_label_config(args) -> tuple[object, dict | None]:
    """(PlotConfig, perception section or None) from --plot-preset and --config (module docstring)."""
    from plot_train.plot.config import PlotConfig, preset

    cfg = preset(args.plot_preset)
    perception_section = None
    if args.config:
        plot_keys, perception_section = _yaml(args.config)
        cfg = PlotConfig.from_dict({**cfg.to_dict(), **plot_keys}, source=args.config)
    return cfg, perception_section


def run(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm import tqdm

    from plot_train.data.atomic import atomic_save_npz, atomic_write_json
    from plot_train.perception.registry import BackendUnavailable, build_perception
    from plot_train.plot.pipeline import label_from_perception, run_perception
    from plot_train.report import Report

    t_start = time.perf_counter()
    cfg, perception_section = load_label_config(args)
    size = int(args.frames or cfg.window)
    if size < 1:
        raise SystemExit("plot-train label: --frames must be >= 1")
    cfg = cfg.replace(window=size)  # provenance and report state the window actually used
    _parse_shard(args.shard)
    out = Path(args.out)
    rep = Report("plot-train label", out)  # created first: its wall clock is the run's
    data = Path(args.data)
    if not data.exists():
        raise SystemExit(f"plot-train label: --data {data} does not exist")
    jobs, synthetic, kw, lidar_seqs, seqs, world = _plan(args, cfg, size, out, data, perception_section)
    mine = _shard(jobs, args)
    try:
        perception = build_perception(**kw, world=world, sequences=lidar_seqs)
    except BackendUnavailable as exc:
        raise SystemExit(f"plot-train label: {exc}") from None
    except (ValueError, FileNotFoundError) as exc:
        raise SystemExit(f"plot-train label: perception backends {kw['segmenter']}/{kw['depth']}/{kw['tracker']}: "
                         f"{exc}") from None
    intrinsics = "from the dataset's calibration files" if not synthetic else "the synthetic world's calibration"
    if args.layout == "video" and seqs:
        from plot_train.plot.command_layouts import video_intrinsics

        intrinsics = video_intrinsics(seqs, perception.depth, kw["depth"],
                                      given=args.intrinsics is not None or bool(args.k_file))
    t_setup = time.perf_counter() - t_start
    provenance = {"perception": perception.identity(), "plot_config": cfg.to_dict(), "layout": args.layout,
                  "data": str(data)}
    todo = [j for j in mine if not _marker(out, j).is_file()]
    summary = {"windows": 0, "skipped_done": len(mine) - len(todo), "frames": 0, "objects": 0, "seconds": 0.0,
               "failed": 0}
    reasons: dict[str, int] = {}
    prev_last: dict[str, object] = {}
    no_detector = perception.segmenter is None
    from plot_train.plot.rerun_recording import open_recorder  # imports rerun only with --rerun
    recorder = open_recorder(args.rerun, truth_data=data)
    bar = tqdm(todo, desc="plot-train label", unit="window", file=sys.stderr)
    for job in bar:
        t0 = time.perf_counter()
        try:
            window = job.load()
            if job.kind == "keyframe":
                job.keyframe = window.keyframe
            labels, tracks, wp = _label(window, perception, cfg, args.pictures or bool(args.rerun), run_perception,
                                        label_from_perception)
            info = _write_window(job, labels, out, provenance)
            if no_detector and tracks is not None:
                atomic_save_npz(out / "tracks" / f"{job.name}.npz", tracks=tracks.tracks,
                                visibility=tracks.visibility, queries=tracks.queries,
                                frame_ids=np.asarray(labels.frame_ids, np.int64))
            link = None
            if job.kind == "sequence" and job.seq_index > 0:
                prev = _previous_last_frame(jobs, job, prev_last)
                if prev is not None:
                    link = _link(prev, window.frames[0], perception, cfg)
            if window.frames:
                prev_last[job.name] = window.frames[-1]
            if args.pictures:
                _pictures(out, job, window, labels)
            if recorder is not None:
                recorder.log_window(job, window, wp, labels)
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
    if recorder is not None:
        print(f"plot-train label: Rerun recording written; open it with: rerun {recorder.close()}", file=sys.stderr)
    t1 = time.perf_counter()
    for seq in sorted({j.sequence for j in mine if j.kind == "sequence"}):
        _assemble_sequence(out, seq, jobs, synthetic)
    t_assemble = time.perf_counter() - t1
    tables = _print_summary(summary, reasons)
    rep.config = {
        "data": str(data), "layout": args.layout, "out": str(out), "frames_per_window": size,
        "shard": args.shard, "limit": args.limit, "config_file": args.config,
        "perception": {k: (str(v) if isinstance(v, Path) else v) for k, v in kw.items()},
        "plot": cfg.to_dict()}
    rep.add("Perception", _perception_md(kw, perception, intrinsics, no_detector))
    for heading, md in tables:
        rep.add(heading, md)
    rep.time("setup (config, index, backends)", t_setup)
    rep.time("labeling (perception + PLOT + writing)", summary["seconds"])
    rep.time("poses / tracking files", t_assemble)
    rep.write()
    return 0 if summary["failed"] == 0 else 1


def _label(window, perception, cfg, return_clouds, run_perception, label_from_perception):
    """label_window's two halves, keeping the tracks (--segmenter none) and WindowPerception (--rerun)."""
    from plot_train.plot.pipeline import WindowLabels

    if len(window.frames) == 0:
        return WindowLabels.empty(window.sequence, [], "empty window: nothing to label"), None, None
    t0 = time.perf_counter()
    wp = run_perception(window, perception, cfg)
    t_perc = time.perf_counter() - t0
    labels = label_from_perception(window, wp, cfg, return_clouds=return_clouds)
    labels.stats["seconds_perception"] = t_perc
    return labels, wp.grounding.tracks, wp


def _perception_md(kw, perception, intrinsics, no_detector) -> str:
    from plot_train.report import markdown_table

    def opts(d):
        return ", ".join(f"{k}={v}" for k, v in sorted(d.items())) or "-"

    rows = [(part, kw[part], opts(kw[f"{part}_options"])) for part in ("segmenter", "depth", "tracker")]
    md = markdown_table(["part", "backend", "options"], rows)
    md += f"\n\nWeights: {kw.get('weights') or '-'}; device: {kw.get('device')}.\n\nIntrinsics: {intrinsics}."
    if no_detector:
        md += ("\n\n--segmenter none: camera motion and point tracks only; label files are written empty, "
               "poses in poses.txt, tracks in tracks/<window>.npz.")
    return md


def _previous_last_frame(jobs, job, cache):
    for j in jobs:
        if j.sequence == job.sequence and j.kind == "sequence" and j.seq_index == job.seq_index - 1:
            if j.name in cache:
                return cache[j.name]
            w = j.load()
            return w.frames[-1] if w.frames else None
    return None


def _yaml(path) -> tuple[dict, dict | None]:
    """(PlotConfig keys, perception section or None) of a --config file.

    A file whose top-level keys are only ``plot`` / ``perception`` is sectioned (configs/kitti_plot.yaml);
    anything else is a plain mapping of PlotConfig keys.
    """
    import yaml

    p = Path(path)
    if not p.is_file():
        raise SystemExit(f"plot-train label: --config {p} does not exist")
    data = yaml.safe_load(p.read_text()) or {}
    if not isinstance(data, dict):
        raise SystemExit(f"plot-train label: {p}: expected a mapping of PlotConfig keys or plot:/perception: sections")
    perception = None
    if data and set(data) <= {"plot", "perception"}:
        perception = data.get("perception")
        if perception is not None and not isinstance(perception, dict):
            raise SystemExit(f"plot-train label: {p}: 'perception' must be a mapping (segmenter, depth, tracker, ...)")
        data = data.get("plot") or {}
        if not isinstance(data, dict):
            raise SystemExit(f"plot-train label: {p}: 'plot' must be a mapping of PlotConfig keys")
    return data, perception


def _pictures(out, job, window, labels):
    from plot_train.plot.viz import draw_boxes_on_frame, save_bev, save_clouds_ply

    save_bev(out / "pictures" / f"{job.name}_bev.png", labels)
    t = labels_keyframe(labels, job) if job.kind == "keyframe" else len(window.frames) // 2
    draw_boxes_on_frame(out / "pictures" / f"{job.name}_frame{t:02d}.png", window.frames[t], labels.objects[t],
                        labels.track_ids[t])
    save_clouds_ply(out / "clouds", job.name, labels)


def _print_summary(s, reasons) -> list[tuple[str, str]]:
    """Print the closing summary tables; returns them as (heading, markdown) for report.md."""
    from plot_train.report import markdown_table

    spf = s["seconds"] / max(1, s["frames"])
    rows = [("windows labeled", s["windows"]), ("windows already done (skipped)", s["skipped_done"]),
            ("windows failed", s["failed"]), ("frames", s["frames"]), ("objects (boxes)", s["objects"]),
            ("seconds / frame", f"{spf:.3f}")]
    tables = [("Summary", markdown_table(["plot-train label", ""], rows))]
    if reasons:
        tables.append(("Logged reasons", markdown_table(
            ["logged reason", "windows"], sorted(reasons.items(), key=lambda kv: -kv[1]))))
    for _, md in tables:
        print("\n" + md)
    return tables
