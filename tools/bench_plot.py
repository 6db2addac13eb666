"""Benchmark of the PLOT labeler on the synthetic world; prints markdown tables (medians).

    OMP_NUM_THREADS=1 .venv/bin/python tools/bench_plot.py [--work DIR] [--seed 1000] [--sequences 3]
        [--frames 40] [--resolution 621 188] [--presets classic clean]  (classic world)

1. raw-label KITTI AP (R40, Car / Pedestrian, BEV and 3D at IoU 0.3 and 0.5, easy/moderate/hard) of
   PLOT and of the single-frame baseline on held-out world seeds (``--seed``), per sim preset;
   camera-motion ATE (m, per frame, against the world's poses, relative to each window's first frame).
2. seconds per frame of the geometry stages alone (perception precomputed) at 10 and 20 objects,
   one 20-frame window at 1242 x 375, median of 3 runs.
3. peak resident memory (MB) of a fresh process labelling one 20-frame window at 1242 x 375
   (perception included).
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

warnings.filterwarnings("ignore", category=RuntimeWarning)


def synth(out: Path, seed: int, sequences: int, frames: int, res, objects: int) -> Path:
    from plot_train.data.synthetic.writer import world_is_complete
    if world_is_complete(out):
        return out
    from plot_train.cli import main

    main(["synth", "--out", str(out), "--sequences", str(sequences), "--frames", str(frames), "--seed", str(seed),
          "--resolution", str(res[0]), str(res[1]), "--objects", str(objects), "--scene", "classic"])
    return out


def ap_table(world: Path, preset: str, window: int = 20, label_config: str | None = None):
    from plot_train.data.synthetic.loader import list_sequences, load_truth, sequence_windows
    from plot_train.eval.kitti_ap import KittiEvalConfig, evaluate_kitti
    from plot_train.eval.labelset import LabelSet
    from plot_train.perception.sim import sim_perception
    from plot_train.plot.config import PlotConfig
    from plot_train.plot.pipeline import label_window, single_frame_baseline

    p = sim_perception(world, preset, seed=0)
    cfg = PlotConfig.from_yaml(label_config) if label_config else PlotConfig()
    gts, plot, base, ates, seqs = [], [], [], [], {}
    for s in list_sequences(world):
        truth = load_truth(world, s)
        for w in sequence_windows(world, s, window):
            lab = label_window(w, p, cfg)
            P = truth.poses[w.frame_ids]
            rel = np.linalg.inv(P[0]) @ P
            ates.append(np.linalg.norm(lab.cam_to_ref[:, :3, 3] - rel[:, :3, 3], axis=1)[1:])
            g_tr, p_tr = {}, {}
            for i, f in enumerate(w.frame_ids):
                gts.append([o for _, o in truth.labels.get(f, [])])
                plot.append(lab.objects[i])
                base.append(single_frame_baseline(w.frames[i], p, cfg).objects[0])
                g_tr[f] = [(tid, o) for tid, o in truth.labels.get(f, []) if o.type != "DontCare"]
                p_tr[f] = list(zip(lab.track_ids[i], lab.objects[i]))
            seqs[f"{s}_{w.frame_ids[0]}"] = (g_tr, p_tr)
    cfg_e = KittiEvalConfig(classes=("Car", "Pedestrian"), iou_thresholds=(0.5, 0.3))
    gt = LabelSet.from_objects(gts)
    res = {name: evaluate_kitti(gt, LabelSet.from_objects(d), cfg_e).to_json() for name, d in
           (("PLOT", plot), ("single-frame", base))}
    n_gt = {c: int(sum(o.type == c for f in gts for o in f)) for c in ("Car", "Pedestrian")}
    extra = {}
    try:  # label accuracy (AP2D / AOE / ASE near-mid-far) and ID switches, from the evaluation package
        from plot_train.eval.label_accuracy import accuracy_to_json, evaluate_label_accuracy
        from plot_train.eval.tracking import evaluate_tracking, tracking_to_json

        gts_nodc = [[o for o in f if o.type != "DontCare"] for f in gts]
        gl = LabelSet.from_objects(gts_nodc)
        extra["labels"] = {name: accuracy_to_json(evaluate_label_accuracy(gl, LabelSet.from_objects(d)))
                           for name, d in (("PLOT", plot), ("single-frame", base))}
        extra["tracking"] = {c: tracking_to_json(evaluate_tracking(seqs, classes=(c,)))
                             for c in ("Car", "Pedestrian")}
    except Exception as exc:  # the evaluation package is another helper's; report, do not fail
        extra["error"] = repr(exc)
    return res, np.concatenate(ates) if ates else np.zeros(0), len(gts), n_gt, extra


def fmt(v):
    return f"{v:.1f}"


def timing(work: Path, objects: int, repeats: int = 3):
    from plot_train.data.synthetic.loader import sequence_windows
    from plot_train.perception.sim import sim_perception
    from plot_train.plot.config import PlotConfig
    from plot_train.plot.pipeline import label_from_perception, run_perception

    world = synth(work / f"timing_{objects}", 7000 + objects, 1, 20, (1242, 375), objects)
    w = sequence_windows(world, "0000", 20)[0]
    cfg = PlotConfig()
    p = sim_perception(world, "default", 0)
    wp = run_perception(w, p, cfg)
    label_from_perception(w, wp, cfg)  # warm-up (imports, Open3D)
    secs, n_obj, stages = [], 0, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        lab = label_from_perception(w, wp, cfg)
        secs.append((time.perf_counter() - t0) / len(w))
        n_obj = len(lab.tracks)
        stages.append({k[8:]: v / len(w) for k, v in lab.stats.items() if k.startswith("seconds_")})
    med = {k: float(np.median([s[k] for s in stages])) for k in stages[0]}
    n_det = float(np.mean([len(i) for i in wp.instances]))
    return float(np.median(secs)), n_obj, n_det, med


def memory_child(world: str) -> None:
    from plot_train.data.synthetic.loader import sequence_windows
    from plot_train.perception.sim import sim_perception
    from plot_train.plot.pipeline import label_window

    w = sequence_windows(world, "0000", 20)[0]
    lab = label_window(w, sim_perception(world, "default", 0), return_clouds=True)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"PEAK_MB {peak_mb:.0f} OBJECTS {len(lab.tracks)}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", default="/tmp/bench_plot")
    ap.add_argument("--seed", type=int, default=1000, help="held-out world seed (tests use 0-100)")
    ap.add_argument("--sequences", type=int, default=3)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--objects", type=int, default=14)
    ap.add_argument("--resolution", type=int, nargs=2, default=(621, 188))
    # the classic world and preset are the ones docs/bench/plot.md's figures were taken on (issue 15
    # left them; the dense world and the monocular-like default have their own rows in synthetic.md)
    ap.add_argument("--presets", nargs="+", default=["classic", "clean"])
    ap.add_argument("--skip-ap", action="store_true")
    ap.add_argument("--skip-timing", action="store_true")
    ap.add_argument("--label-config", default=None,
                    help="YAML of PlotConfig keys (as plot-train label --config) for the AP tables' labeler")
    ap.add_argument("--memory-child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.memory_child:
        memory_child(args.memory_child)
        return 0
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    if not args.skip_ap:
        world = synth(work / f"ap_seed{args.seed}", args.seed, args.sequences, args.frames, args.resolution,
                      args.objects)
        print(f"## Raw-label AP (R40, %), synthetic world seed {args.seed}: {args.sequences} sequences x "
              f"{args.frames} frames at {args.resolution[0]}x{args.resolution[1]}, 20-frame windows\n")
        for preset in args.presets:
            t0 = time.perf_counter()
            res, ate, n_frames, n_gt, extra = ap_table(world, preset, label_config=args.label_config)
            print(f"### sim preset `{preset}` ({n_frames} frames, GT rows {n_gt}, {time.perf_counter() - t0:.0f} s)\n")
            print("| labeler | class | AP_BEV@0.5 E/M/H | AP_3D@0.5 E/M/H | AP_BEV@0.3 E/M/H | AP_3D@0.3 E/M/H |")
            print("|---|---|---|---|---|---|")
            for name, r in res.items():
                for c in ("Car", "Pedestrian"):
                    cells = []
                    for iou in ("0.5", "0.3"):
                        for m in ("bev", "3d"):
                            cells.append("/".join(fmt(v) for v in r[c][m]["R40"][iou]))
                    print(f"| {name} | {c} | {cells[0]} | {cells[1]} | {cells[2]} | {cells[3]} |")
            print(f"\ncamera-motion ATE (m, per frame vs window start): median {np.median(ate):.3f}, "
                  f"mean {ate.mean():.3f}, p90 {np.percentile(ate, 90):.3f}, max {ate.max():.3f}\n")
            if "labels" in extra:
                print("| labeler | class | AP2D all/near/mid/far (%) | AOE (rad) | ASE |")
                print("|---|---|---|---|---|")
                for name, tab in extra["labels"].items():
                    for c in ("Car", "Pedestrian"):
                        b = tab[c]["all"]
                        keys = list(b)
                        ap = "/".join("-" if b[k]["AP2D"] is None else f"{b[k]['AP2D']:.1f}" for k in keys)
                        aoe = "/".join("-" if b[k]["AOE"] is None else f"{b[k]['AOE']:.2f}" for k in keys)
                        ase = "/".join("-" if b[k]["ASE"] is None else f"{b[k]['ASE']:.2f}" for k in keys)
                        print(f"| {name} | {c} | {ap} ({'/'.join(keys)}) | {aoe} | {ase} |")
                print()
                for c, tr in extra["tracking"].items():
                    o = tr.get("OVERALL", {})
                    print(f"tracking {c} (per window, BEV gate 2 m): {o}")
                print()
            elif "error" in extra:
                print(f"(label accuracy / tracking not measured: {extra['error']})\n")
    if not args.skip_timing:
        print("## Seconds per frame, geometry stages only (perception precomputed), 20-frame window 1242x375\n")
        print("| objects in world | detections / frame | tracks | s / frame | grounding-free stages (camera, memory, "
              "fusion, motion, boxes) |")
        print("|---|---|---|---|---|")
        for n in (10, 20):
            spf, n_obj, n_det, st = timing(work, n)
            parts = ", ".join(f"{k} {st[k]:.3f}" for k in ("camera_motion", "memory", "fusion", "motion", "boxes")
                              if k in st)
            print(f"| {n} | {n_det:.1f} | {n_obj} | {spf:.3f} | {parts} |")
        world = str(synth(work / "timing_20", 7020, 1, 20, (1242, 375), 20))
        r = subprocess.run([sys.executable, __file__, "--memory-child", world], capture_output=True, text=True)
        line = [ln for ln in r.stdout.splitlines() if ln.startswith("PEAK_MB")]
        print(f"\npeak memory, one 20-frame window at 1242x375 with perception (fresh process): "
              f"{line[0] if line else r.stderr[-500:]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
