"""The benchmark suite (issue 9 §3): prints one markdown table per part, medians of --repeats runs.

    OMP_NUM_THREADS=2 .venv/bin/python tools/bench.py [--only labeling window render flow eval detector loader]
        [--repeats 3] [--resolution 621 188] [--work DIR]

Parts:
  labeling  PLOT seconds per frame vs objects per scene (5 / 10 / 20 / 40), 20-frame window,
            simulated perception (preset default): perception, geometry and total; growth fitted
            as the log-log slope of time vs objects (1 = linear).
  window    PLOT seconds per window and per frame vs window length (1 ... 40 frames), 10 objects;
            growth = log-log slope of seconds per window vs frames (1 = linear).
  render    synthetic renderer frames/s (tools/bench_render.py ``bench``).
  flow      DIS flow tracker frames/s and accuracy (tools/bench_flow.py ``bench_synthetic``).
  eval      KITTI AP evaluator seconds on 3,769 frames (tools/bench_eval.py ``main``).
  detector  detector images/s forward+backward, small and official configs, CPU
            (tools/bench_detector.py, one fresh process per config).
  loader    detector data-loader samples/s: per sample on a cache miss / hit (tools/bench_pseudo.py), and
            per epoch through the PLOT label source: first epoch on an empty
            cache (misses label their window; the window's other keyframes are then hits) and second
            epoch (all hits: pure loading).
Worlds are written under --work (default a temporary folder) and reused between parts.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

PARTS = ("labeling", "window", "render", "flow", "eval", "detector", "loader")


def machine() -> str:
    import platform

    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load average "
            f"{os.getloadavg()[0]:.1f}, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")


def world(work: Path, seed: int, frames: int, objects: int, res: tuple[int, int], sequences: int = 1) -> Path:
    from plot_train.ablation.bench_set import ensure_world

    return ensure_world(work, seed, sequences, frames=frames, width=res[0], height=res[1], n_objects=objects)


def growth(x, y) -> float:
    """Log-log slope of y vs x (1 = linear, 0 = constant, 2 = quadratic)."""
    x, y = np.log(np.asarray(x, float)), np.log(np.maximum(np.asarray(y, float), 1e-9))
    return float(np.polyfit(x, y, 1)[0])


def time_window(root: Path, size: int, repeats: int, start: int = 0) -> dict:
    """Median seconds of label_window on frames [start, start + size) of sequence 0000."""
    from plot_train.data.frames import Window
    from plot_train.data.synthetic.loader import load_synthetic_sequence
    from plot_train.perception.sim import sim_perception
    from plot_train.plot.config import PlotConfig
    from plot_train.plot.pipeline import label_window

    frames, _ = load_synthetic_sequence(root, "0000", list(range(start, start + size)))
    win = Window("0000", frames)
    perception = sim_perception(root, "default", 0)
    cfg = PlotConfig(window=size)
    tot, geo, n = [], [], 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        lab = label_window(win, perception, cfg)
        tot.append(time.perf_counter() - t0)
        geo.append(lab.stats.get("seconds_geometry", 0.0))
        n = sum(len(o) for o in lab.objects)
    med = statistics.median
    return {"total": med(tot), "geometry": med(geo), "perception": med(tot) - med(geo), "boxes": n}


def part_labeling(a) -> None:
    objs = (5, 10, 20, 40)
    rows = []
    for n in objs:
        r = time_window(world(a.work, 71, 20, n, a.resolution), 20, a.repeats)
        rows.append((n, r))
    print(f"### PLOT labeling vs objects (20-frame window, {a.resolution[0]}x{a.resolution[1]}, sim perception "
          f"preset default, median of {a.repeats})\n")
    print("| objects in scene | boxes labeled (window) | total s/frame | perception s/frame | geometry s/frame |")
    print("|---|---|---|---|---|")
    for n, r in rows:
        print(f"| {n} | {r['boxes']} | {r['total'] / 20:.3f} | {r['perception'] / 20:.3f} | {r['geometry'] / 20:.3f} |")
    print(f"\ngrowth (log-log slope vs objects; 1 = linear): total {growth(objs, [r['total'] for _, r in rows]):.2f}, "
          f"geometry {growth(objs, [r['geometry'] for _, r in rows]):.2f}\n")


def part_window(a) -> None:
    root = world(a.work, 72, 40, 10, a.resolution)
    sizes = (1, 2, 5, 10, 20, 40)
    rows = [(w, time_window(root, w, a.repeats)) for w in sizes]
    print(f"### PLOT labeling vs window length (10 objects, {a.resolution[0]}x{a.resolution[1]}, median of "
          f"{a.repeats})\n")
    print("| frames | s/window total | s/window geometry | total s/frame | geometry s/frame |")
    print("|---|---|---|---|---|")
    for w, r in rows:
        print(f"| {w} | {r['total']:.2f} | {r['geometry']:.2f} | {r['total'] / w:.3f} | {r['geometry'] / w:.3f} |")
    big = [(w, r) for w, r in rows if w >= 5]
    print(f"\ngrowth of s/window vs frames (log-log slope over 5-40 frames; 1 = linear): total "
          f"{growth([w for w, _ in big], [r['total'] for _, r in big]):.2f}, geometry "
          f"{growth([w for w, _ in big], [r['geometry'] for _, r in big]):.2f}\n")


def part_render(a) -> None:
    import bench_render

    print(f"### Synthetic renderer (tools/bench_render.py bench, 10 frames, threads {a.threads})\n")
    print("| resolution | objects | render ms/frame | renderer frames/s | full writer ms/frame |")
    print("|---|---|---|---|---|")
    for res in ((1242, 375), tuple(a.resolution)):
        r = bench_render.bench(res[0], res[1], 10, 10, a.threads)
        print(f"| {r['res']} | {r['objects']} | {r['render_ms']:.1f} | {r['fps']:.1f} | {r['write_ms']:.1f} |")
    print()


def part_flow(a) -> None:
    import bench_flow

    root = world(a.work, 72, 40, 10, a.resolution)
    rows = bench_flow.bench_synthetic(str(root), ["ultrafast", "fast", "medium"], 20, 24)
    print(f"### DIS flow tracker (tools/bench_flow.py bench_synthetic, 20-frame windows, "
          f"{a.resolution[0]}x{a.resolution[1]})\n")
    print("| DIS preset | frames/s | EPE bg @1 / @19 px | EPE obj @1 / @19 px | visibility P / R |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['preset']} | {r['fps']:.1f} | {r['bg1']:.2f} / {r['bg19']:.2f} | {r['obj1']:.2f} / "
              f"{r['obj19']:.2f} | {r['precision']:.2f} / {r['recall']:.2f} |")
    print()


def part_eval(a) -> None:
    import bench_eval

    print("### KITTI AP evaluator (tools/bench_eval.py, 3,769 frames of real KITTI labels)\n")
    bench_eval.main(["--frames", "3769", "--repeats", str(a.repeats)])
    print()


def part_detector(a) -> None:
    print("### Detector forward+backward on the CPU (tools/bench_detector.py)\n")
    cmd = [sys.executable, str(ROOT / "tools" / "bench_detector.py"), "--configs", "configs/monodetr_small.yaml",
           "configs/monodetr_kitti.yaml", "--batch", "2", "--iters", str(max(2, a.repeats)), "--device", "cpu"]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if out.returncode:
        print(f"bench_detector failed ({out.returncode}):\n{out.stderr[-2000:]}")
        return
    lines = out.stdout.strip().splitlines()
    print("\n".join(lines))
    print("\nimages/s = 1 / (fwd+bwd s/image):")
    for ln in lines:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        if ln.startswith("| configs/"):
            print(f"- {cells[0]}: {1.0 / float(cells[5]):.2f} images/s")
    print()


def part_loader(a) -> None:
    print("### Data loader, per sample (tools/bench_pseudo.py: label-cache miss vs hit)\n")
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "bench_pseudo.py"), "--repeats", str(a.repeats)],
                         cwd=ROOT, capture_output=True, text=True)
    print(out.stdout.strip() if out.returncode == 0 else f"bench_pseudo failed ({out.returncode}):\n{out.stderr[-2000:]}")
    print()
    from plot_train.data.kitti.splits import read_split
    from plot_train.plot.windows import synthetic_keyframe_tasks
    from plot_train.pseudo.source import PlotLabelSource, PseudoSettings
    from plot_train.train.config import AugmentConfig
    from plot_train.train.kitti_dataset import KittiDetectionDataset

    root = world(a.work, 73, 60, 10, a.resolution, sequences=2)  # 4 keyframes per sequence, 3 windows
    obj = root / "object" / "training"
    ids = read_split(obj, "trainval")
    settings = PseudoSettings()
    specs = synthetic_keyframe_tasks(root, ids, mode=settings.window_mode, size=settings.window)
    rates = {"miss": [], "hit": []}
    for _ in range(a.repeats):
        with tempfile.TemporaryDirectory() as cache:
            src = PlotLabelSource(specs=specs, cache_dir=cache, plot_config=settings.plot,
                                  perception=settings.perception)
            ds = KittiDetectionDataset(root=obj, split=ids, resolution=(640, 192), classes=("Car", "Pedestrian"),
                                       augment=AugmentConfig(), label_source=src)
            for key in ("miss", "hit"):
                t0 = time.perf_counter()
                for i in range(len(ds)):
                    ds[i]
                rates[key].append(len(ds) / (time.perf_counter() - t0))
    windows = len({s.window_key() for s in specs.values()})
    print(f"### Data loader: KittiDetectionDataset + PlotLabelSource ({len(ids)} keyframes in {windows} windows, "
          f"perception {settings.perception['segmenter']}/{settings.perception['depth']}/"
          f"{settings.perception['tracker']}, one process, median of {a.repeats})\n")
    print("| epoch | samples/s |\n|---|---|")
    print(f"| first (empty cache: each window labeled once) | {statistics.median(rates['miss']):.2f} |")
    print(f"| second (cache hits only) | {statistics.median(rates['hit']):.1f} |\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", nargs="+", choices=PARTS, default=list(PARTS))
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--resolution", type=int, nargs=2, default=[621, 188])
    p.add_argument("--threads", type=int, default=2, help="renderer threads")
    p.add_argument("--work", default=None, help="folder for the worlds (default: a temporary folder)")
    a = p.parse_args(argv)
    tmp = None
    if a.work is None:
        tmp = tempfile.TemporaryDirectory()
        a.work = Path(tmp.name)
    a.work = Path(a.work)
    a.resolution = tuple(a.resolution)
    print(f"machine: {machine()}\n")
    for part in a.only:
        t0 = time.perf_counter()
        globals()[f"part_{part}"](a)
        print(f"({part}: {time.perf_counter() - t0:.0f} s; load average {os.getloadavg()[0]:.1f})\n", flush=True)
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
