"""Calibrate / check the simulated perception presets against the paper's anchors.

    OMP_NUM_THREADS=2 .venv/bin/python tools/calibrate_sim.py [--world DIR] [--sequences 3]
        [--frames 30] [--resolution 621 188] [--scene dense] [--seed 900] [--ate] [--presets default clean ...]

Writes a synthetic world (unless --world names one), then measures on every frame:
  * depth RMSE / AbsRel of SimDepth on pixels with GT depth in (0, 80] m (the paper's Tab. 6
    anchor: RMSE 3.72 m on a Waymo scene with its depth model);
  * single-frame detection recall of SimSegmenter by range of the object's depth z
    (0-30, 30-50, 50+ m; labeled objects, DontCare excluded): a GT object is found when a
    returned mask has IoU >= 0.5 with its visible mask (anchor: 66 / 60 / 48 %);
  * false positives per frame and the share of class flips among found objects;
  * with --ate: PLOT's own camera-motion ATE per 20-frame window (``pose_ate``; paper 0.204 m).
The default seed 900 is held out: no test, bench world or the tuning (seed 700) uses it.
Prints markdown tables.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

BINS = ((0.0, 30.0, "0-30 m"), (30.0, 50.0, "30-50 m"), (50.0, 1e9, "50+ m"))


def measure(world: Path, preset: str, seed: int = 0) -> dict:
    from plot_train.data.synthetic.loader import list_sequences, load_synthetic_sequence
    from plot_train.perception.sim import SimDepth, SimSegmenter

    dep = SimDepth(world, preset, seed)
    seg = SimSegmenter(world, preset, seed)
    se, ae, n_px = 0.0, 0.0, 0
    found = {b[2]: [] for b in BINS}
    fps, flips, dets = 0, 0, 0
    n_frames = 0
    for name in list_sequences(world):
        frames, gt = load_synthetic_sequence(world, name)
        for t, f in enumerate(frames):
            d = gt.depth(t).astype(np.float64)
            v = (d > 0) & (d <= 80.0)
            e = dep.estimate(f).depth.astype(np.float64)[v] - d[v]
            se += float(np.sum(e**2))
            ae += float(np.sum(np.abs(e) / d[v]))
            n_px += int(v.sum())
            ins = seg.segment(f, ["Car", "Pedestrian", "Cyclist"])
            inst = gt.instance(t)
            n_frames += 1
            matched = set()
            for m, c in zip(ins.masks, ins.classes):
                ids, cnt = np.unique(inst[m], return_counts=True)
                best, best_iou = None, 0.0
                for i, k in zip(ids, cnt):
                    if i == 0:
                        continue
                    iou = k / (m.sum() + (inst == i).sum() - k)
                    if iou > best_iou:
                        best, best_iou = int(i), iou
                if best is None or best_iou < 0.5:
                    fps += 1
                    continue
                matched.add(best)
                dets += 1
                flips += c != gt.classes[gt.index_of_track(best - 1)]
            for j, tid in enumerate(gt.track_ids):
                if gt.written[t, j] != 1:
                    continue
                z = gt.box7[t, j, 2]
                for lo, hi, label in BINS:
                    if lo <= z < hi:
                        found[label].append(tid + 1 in matched)
    return {
        "preset": preset, "rmse": np.sqrt(se / max(n_px, 1)), "absrel": ae / max(n_px, 1),
        "recall": {k: (float(np.mean(v)) if v else float("nan"), len(v)) for k, v in found.items()},
        "fp_per_frame": fps / max(n_frames, 1), "flip_share": flips / max(dets, 1), "frames": n_frames,
    }


def pose_ate(world: Path, preset: str, window: int = 20, seed: int = 0) -> dict:
    """PLOT's own camera motion (Eq. 4 on the preset's segmenter, depth and tracker, default
    PlotConfig) on every ``window``-frame window of ``world``: per window the RMSE over its frames
    of the camera-position error (m) against the truth, both relative to the window's first frame."""
    from plot_train.data.synthetic.loader import list_sequences, load_truth, sequence_windows
    from plot_train.perception.sim import sim_perception
    from plot_train.plot.config import PlotConfig
    from plot_train.plot.pipeline import background_camera_motion, depths_for_tracks, run_perception

    per = sim_perception(world, preset, seed)
    cfg = PlotConfig()
    rmse = []
    for name in list_sequences(world):
        truth = load_truth(world, name)
        for w in sequence_windows(world, name, window):
            if len(w.frames) < window:
                continue
            wp = run_perception(w, per, cfg)
            cm = background_camera_motion(wp.grounding, depths_for_tracks(wp.depths), np.asarray(w.frames[0].K),
                                          cfg.camera, with_scale=cfg.with_scale, seed=cfg.seed)
            ids = [f.key[1] for f in w.frames]
            P = truth.poses[ids]
            rel = np.linalg.inv(P[0]) @ P
            err = np.linalg.norm(cm.cam_to_ref[:, :3, 3] - rel[:, :3, 3], axis=1)
            rmse.append(float(np.sqrt(np.mean(err**2))))
    r = np.array(rmse)
    return {"windows": len(r), "mean": float(r.mean()) if len(r) else float("nan"),
            "median": float(np.median(r)) if len(r) else float("nan")}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--world", type=Path, default=None, help="an existing synthetic world folder")
    p.add_argument("--sequences", type=int, default=3)
    p.add_argument("--frames", type=int, default=30)
    p.add_argument("--resolution", type=int, nargs=2, default=[621, 188])
    p.add_argument("--objects", type=int, default=16, help="classic scene only")
    p.add_argument("--scene", choices=["dense", "classic"], default="dense")
    p.add_argument("--seed", type=int, default=900,
                   help="world seed (default 900: held out from the tests' and the bench's seeds; 700 tuned)")
    p.add_argument("--ate", action="store_true", help="also PLOT's camera ATE per 20-frame window (slower)")
    p.add_argument("--presets", nargs="+", default=["clean", "default", "range0.04_patch0.3", "range0.08_patch0.3",
                                                    "range0.08_patch0.6", "jitter0.02", "jitter0.04"])
    args = p.parse_args()
    tmp = None
    world = args.world
    if world is None:
        from plot_train.data.synthetic.config import WorldConfig
        from plot_train.data.synthetic.writer import write_world

        tmp = tempfile.TemporaryDirectory()
        world = Path(tmp.name) / "world"
        cfg = WorldConfig(width=args.resolution[0], height=args.resolution[1], frames=args.frames,
                          n_objects=args.objects, scene=args.scene)
        write_world(world, sequences=args.sequences, seed=args.seed, config=cfg, log=None)
    rows = [measure(world, pr) for pr in args.presets]
    for r in rows:
        r["ate"] = pose_ate(world, r["preset"]) if args.ate else None
    if args.world is not None:  # the generation flags did not make it: name the folder instead
        print(f"world: {args.world}")
    else:
        count = f"{args.objects} objects" if args.scene == "classic" else "dense scene"
        print(f"world: {args.sequences} sequences x {args.frames} frames, {args.resolution[0]}x{args.resolution[1]}, "
              f"{count}, seed {args.seed}")
    print()
    print("| preset | depth RMSE m (GT <= 80 m) | AbsRel | camera ATE m per 20-frame window (mean / median) "
          "| recall 0-30 m | recall 30-50 m | recall 50+ m | FP / frame | class flips |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        rec = " | ".join(f"{100 * r['recall'][b[2]][0]:.1f} % (n={r['recall'][b[2]][1]})" for b in BINS)
        ate = f"{r['ate']['mean']:.3f} / {r['ate']['median']:.3f} (n={r['ate']['windows']})" if r["ate"] else "-"
        print(f"| {r['preset']} | {r['rmse']:.2f} | {r['absrel']:.3f} | {ate} | {rec} | {r['fp_per_frame']:.2f} | "
              f"{100 * r['flip_share']:.1f} % |")
    print()
    print("anchors (paper): depth RMSE 3.72 m (Tab. 6, Waymo scene); camera ATE 0.204 m per 20-frame window "
          "(target 0.15-0.30); single-frame AP2D 66 / 60 / 48 % near / mid / far (label-accuracy table)")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
