"""``plot-train label``: run PLOT over a dataset's windows and write KITTI pseudo-labels.

    plot-train label --data DIR --layout {synthetic,kitti-object,kitti-raw,kitti-tracking,kitti360,video}
                     --out DIR [--backend sim|flow] [--segmenter S --depth D --tracker T --weights DIR]
                     [--boxes PATH [--boxes-format kitti|mot] [--boxes-class Car]] [--config FILE]
                     [--frames N] [--shard i/N] [--pictures] [--limit K] [--rerun FILE.rrd]
                     [--engine serial|ray [--address auto|HOST:PORT] [--workers N] [--gpus-per-worker G]
                      [--cpus-per-worker C]]

Engines: each window is a WindowTask labeled and written by a worker (plot_train/plot/engine.py);
--engine serial (default) runs them here in order, --engine ray on a pool of Ray actors with the same
bytes out (plot_train/plot/engine_ray.py, docs/label_at_scale.md).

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
import sys
import time
from pathlib import Path

LAYOUTS = ("synthetic", "kitti-object", "kitti-raw", "kitti-tracking", "kitti360", "video")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``plot-train label`` (cheap: no heavy imports)."""
    from plot_train.perception.arguments import add_perception_arguments
    from plot_train.perception.registry import SHORTHANDS
    from plot_train.plot.engine_ray import add_engine_arguments

    parser.add_argument("--data", required=True, help="dataset folder (synthetic world, KITTI root, video file "
                                                      "or frame folder)")
    parser.add_argument("--layout", required=True, choices=LAYOUTS)
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--backend", default=None, choices=SHORTHANDS,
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
                        "labeled windows (extra viz; open it with: rerun FILE.rrd; serial engine only)")
    add_engine_arguments(parser)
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


def _shard(tasks: list, args) -> list:
    shard_i, shard_n = _parse_shard(args.shard)
    mine = [t for k, t in enumerate(tasks) if k % shard_n == shard_i]
    return mine if args.limit is None else mine[: args.limit]


def load_label_config(args) -> tuple[object, dict | None]:
    """(PlotConfig, perception section or None) from --plot-preset and --config (module docstring)."""
    from plot_train.plot.config import preset

    cfg = preset(args.plot_preset)
    perception_section = None
    if args.config:
        plot_keys, perception_section = _yaml(args.config)
        cfg = cfg.updated(plot_keys, source=args.config)
    return cfg, perception_section


def _build_perception(kw: dict, world, plan, mine: list):
    """(build_perception keywords with world and sequences, Perception); SystemExit naming the backends."""
    from plot_train.perception.registry import DEPTHS, BackendUnavailable, build_perception
    from plot_train.plot.command_layouts import object_drives

    lidar_seqs = plan.sequences
    if plan.object_source is not None and "sequences" in DEPTHS.get(kw["depth"]).needs:
        # only the drives this shard reads are indexed (each a directory listing)
        lidar_seqs = object_drives(plan.object_source, [int(t.frame_names[0]) for t in mine])
    try:
        perception = build_perception(**kw, world=world, sequences=lidar_seqs)
    except BackendUnavailable as exc:
        raise SystemExit(f"plot-train label: {exc}") from None
    except (ValueError, FileNotFoundError) as exc:
        raise SystemExit(f"plot-train label: perception backends {kw['segmenter']}/{kw['depth']}/{kw['tracker']}: "
                         f"{exc}") from None
    return {**kw, "world": world, "sequences": lidar_seqs}, perception


class _Tally:
    """``on_result`` of the engine: the progress bar and the closing summary's counts."""

    def __init__(self, skipped: int, todo: int) -> None:
        from tqdm import tqdm

        self.summary = {"windows": 0, "skipped_done": skipped, "frames": 0, "objects": 0, "seconds": 0.0,
                        "failed": 0}
        self.reasons: dict[str, int] = {}
        self.bar = tqdm(total=todo, desc="plot-train label", unit="window", file=sys.stderr)

    def __call__(self, task, result) -> None:
        if isinstance(result, BaseException):
            self.summary["failed"] += 1
            self._count(f"error {type(result).__name__}")
            print(f"plot-train label: window {task.name} failed: {result}", file=sys.stderr)
        else:
            for key in result["reasons"]:
                self._count(key)
            self.summary["windows"] += 1
            self.summary["frames"] += result["frames"]
            self.summary["objects"] += result["objects"]
            self.summary["seconds"] += result["seconds"]
        self.bar.update(1)

    def _count(self, key: str) -> None:
        self.reasons[key] = self.reasons.get(key, 0) + 1


def run(args: argparse.Namespace) -> int:
    from plot_train.plot.command_backends import find_world, resolve_perception
    from plot_train.plot.command_layouts import is_synthetic, plan_windows, video_intrinsics
    from plot_train.plot.engine_ray import engine_from_args
    from plot_train.plot.label_store import KittiFolderStore
    from plot_train.plot.sequence import WindowPictures, WorkerFactory, assemble_sequence
    from plot_train.plot.windows import with_intrinsics
    from plot_train.report import Report

    t_start = time.perf_counter()
    engine = engine_from_args(args)
    if args.rerun and engine.name != "serial":
        raise SystemExit("plot-train label: --rerun records in this process: it needs --engine serial")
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
    world = find_world(args)
    kw = resolve_perception(args, perception_section, synthetic=is_synthetic(args), layout=args.layout, world=world)
    plan = plan_windows(args, size)
    mine = _shard(plan.tasks, args)
    build_kw, perception = _build_perception(kw, world, plan, mine)
    intrinsics = "from the dataset's calibration files" if not plan.synthetic else "the synthetic world's calibration"
    if args.layout == "video" and plan.sequences:
        intrinsics, estimated = video_intrinsics(plan.sequences, perception.depth, kw["depth"],
                                                 given=args.intrinsics is not None or bool(args.k_file))
        mine = with_intrinsics(mine, estimated)
    t_setup = time.perf_counter() - t_start
    provenance = {"perception": perception.identity(), "plot_config": cfg.to_dict(), "layout": args.layout,
                  "data": str(data)}
    store = KittiFolderStore(out, provenance=provenance, synthetic_layout=plan.synthetic)
    todo = [t for t in mine if not store.done(t)]
    no_detector = perception.segmenter is None
    tally = _Tally(skipped=len(mine) - len(todo), todo=len(todo))
    hooks = [WindowPictures(out)] if args.pictures else []
    from plot_train.plot.rerun_recording import open_recorder  # imports rerun only with --rerun

    recorder = open_recorder(args.rerun, truth_data=data)
    hooks += [recorder] if recorder is not None else []
    make_worker = WorkerFactory(build_kw, cfg, store, hooks=tuple(hooks), return_clouds=args.pictures or bool(recorder),
                                keep_tracks=no_detector, perception=perception)
    engine_run = engine.run(todo, make_worker, tally)
    if recorder is not None:
        print(f"plot-train label: Rerun recording written; open it with: rerun {recorder.close()}", file=sys.stderr)
    tally.bar.close()
    t1 = time.perf_counter()
    for seq in sorted({t.sequence for t in mine if t.kind == "sequence"}):
        assemble_sequence(store, seq, plan.tasks, cfg.camera.link_rule)
    t_assemble = time.perf_counter() - t1
    tables = _print_summary(tally.summary, tally.reasons, engine_run.tables())
    rep.config = {
        "data": str(data), "layout": args.layout, "out": str(out), "frames_per_window": size,
        "shard": args.shard, "limit": args.limit, "config_file": args.config,
        "perception": {k: (str(v) if isinstance(v, Path) else v) for k, v in kw.items()},
        "plot": cfg.to_dict()}
    rep.add("Perception", _perception_md(kw, perception, intrinsics, no_detector))
    for heading, md in tables:
        rep.add(heading, md)
    rep.time("setup (config, index, backends)", t_setup)
    rep.time(f"labeling (perception + PLOT + writing; {engine.name} engine, wall)", engine_run.seconds)
    rep.time("poses / tracking files", t_assemble)
    rep.write()
    return 0 if tally.summary["failed"] == 0 else 1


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


def _print_summary(s, reasons, extra=()) -> list[tuple[str, str]]:
    """Print the closing summary tables; returns them as (heading, markdown) for report.md."""
    from plot_train.report import markdown_table

    spf = s["seconds"] / max(1, s["frames"])
    rows = [("windows labeled", s["windows"]), ("windows already done (skipped)", s["skipped_done"]),
            ("windows failed", s["failed"]), ("frames", s["frames"]), ("objects (boxes)", s["objects"]),
            ("seconds / frame", f"{spf:.3f}")]
    tables = [("Summary", markdown_table(["plot-train label", ""], rows))]
    if reasons:
        tables.append(("Logged reasons", markdown_table(
            ["logged reason", "windows"], sorted(reasons.items(), key=lambda kv: (-kv[1], kv[0])))))
    tables += list(extra)
    for _, md in tables:
        print("\n" + md)
    return tables
