"""Fingerprint every output of the labeler, the label cache and the detector loop, to prove a refactor
changed nothing: run it on two revisions and diff the manifests.

What it runs (through the ``plot-train`` command line only, so the same script works on any revision):
    1. ``plot-train synth`` a 2-sequence x 40-frame world at 621 x 188 (seed 1, keyframe stride 4);
    2. ``plot-train label`` on it in the ``kitti-object`` and ``synthetic`` layouts (``--pictures`` for
       the PLY clouds), with the sim backends and with ``--backend flow``, and ``plot-train evaluate``
       of each (``--json``, ``--labels``, ``--tracking``);
    3. the real KITTI raw clip (``../shared/data/kitti_raw_clip``, skipped when absent): 2D boxes of
       the Velodyne vehicle clusters, then ``label --layout kitti-raw --segmenter boxes --depth lidar
       --tracker flow`` and the same with ``--segmenter none``;
    4. ``plot-train demo --quick`` (label cache, training, standalone comparison), unless
       ``--skip-demo``.

Manifest: one sha256 per output file (label-cache entries are listed by body, since their names
hash the absolute world path) (PNG pictures and ``report.md`` files, which hold wall-clock
times, are left out); JSON files are hashed after dropping keys that hold timings (``seconds*``,
``*_s``, ``elapsed``, ``wall``, ``time``) and absolute paths of the work folder are replaced by
``<WORK>``, so two work folders compare.

    .venv/bin/python tools/snapshot_outputs.py --work /tmp/snap_new --manifest /tmp/new.json
    .venv/bin/python tools/snapshot_outputs.py --compare /tmp/old.json /tmp/new.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

TIMING_KEYS = ("seconds", "elapsed", "wall", "time", "duration", "timestamp", "date", "images_per_s",
               "windows_per_s", "frames_per_s")
SKIP_SUFFIXES = (".png", ".ckpt", ".lock")
SKIP_NAMES = ("report.md", "hparams.yaml", "metrics.csv", "snapshot.log")


def _is_timing(key: str) -> bool:
    k = key.lower()
    return any(t in k for t in TIMING_KEYS) or k.endswith("_s")


def _scrub(obj, work: str):
    if isinstance(obj, dict):
        return {k: _scrub(v, work) for k, v in obj.items() if not _is_timing(str(k))}
    if isinstance(obj, list):
        return [_scrub(v, work) for v in obj]
    if isinstance(obj, str):
        return obj.replace(work, "<WORK>")
    return obj


def file_digest(path: Path, work: str) -> str:
    data = path.read_bytes()
    if path.suffix == ".json":
        try:
            obj = json.loads(data)
            if "label_cache" in path.parts and isinstance(obj, dict):
                # the entry's own key and checksum hash the absolute world path
                obj = {k: v for k, v in obj.items() if k not in ("key", "sha256")}
            data = json.dumps(_scrub(obj, work), sort_keys=True).encode()
        except ValueError:
            pass
    elif path.suffix in (".txt", ".md", ".yaml", ".csv"):
        data = data.replace(work.encode(), b"<WORK>")
    return hashlib.sha256(data).hexdigest()


def manifest(root: Path) -> dict[str, str]:
    work = str(root)
    out = {}
    for path in sorted(root.rglob("*")):
        if not path.is_file() or path.suffix in SKIP_SUFFIXES or path.name in SKIP_NAMES:
            continue
        rel = path.relative_to(root).as_posix()
        if "/lightning_logs/" in f"/{rel}" or rel.startswith("world/") or "/world/" in rel:
            continue
        digest = file_digest(path, work)
        if "label_cache/" in rel:
            # a cache entry's name hashes the window identity, which holds the world's absolute path:
            # entries are compared by their bodies (a run in the same --work folder compares names too)
            rel = rel.split("label_cache/")[0] + "label_cache/body:" + digest
        out[rel] = digest
    return out


def _run(cmd: list[str], log) -> None:
    log.write("$ " + " ".join(cmd) + "\n")
    log.flush()
    res = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT)
    if res.returncode != 0:
        raise SystemExit(f"failed ({res.returncode}): {' '.join(cmd)} (see the log)")


def _lidar_boxes(clip: Path, out: Path, py: str, log) -> None:
    code = (
        "import sys; from pathlib import Path\n"
        "from plot_train.data.loaders.kitti_raw import load_kitti_raw\n"
        "from plot_train.data.loaders.lidar_odometry import lidar_reference_trajectory, write_lidar_boxes\n"
        "seq = load_kitti_raw(sys.argv[1])[0]\n"
        "ref = lidar_reference_trajectory(seq, remove_vehicles=True)\n"
        "write_lidar_boxes(ref, seq, Path(sys.argv[2]) / seq.name)\n"
    )
    _run([py, "-c", code, str(clip), str(out)], log)


def run_all(work: Path, skip_demo: bool, shared: Path | None, lidar_boxes: Path | None = None) -> None:
    work.mkdir(parents=True, exist_ok=True)
    bindir = Path(sys.executable).parent
    pt = str(bindir / "plot-train")
    py = sys.executable
    world = work / "world"
    with open(work / "snapshot.log", "w") as log:
        _run([pt, "synth", "--out", str(world), "--sequences", "2", "--frames", "40", "--keyframe-stride", "4",
              "--seed", "1", "--resolution", "621", "188", "--scene", "classic"], log)
        gt_obj = world / "object" / "training" / "label_2"
        for backend in ("sim", "flow"):
            obj = work / f"obj_{backend}"
            seq = work / f"seq_{backend}"
            _run([pt, "label", "--data", str(world), "--layout", "kitti-object", "--out", str(obj),
                  "--backend", backend], log)
            _run([pt, "label", "--data", str(world), "--layout", "synthetic", "--out", str(seq),
                  "--backend", backend, "--pictures"], log)
            _run([pt, "evaluate", "--gt", str(gt_obj), "--pred", str(obj / "training" / "label_2"),
                  "--iou", "0.5", "0.3", "--labels", "--json", str(work / f"eval_obj_{backend}.json")], log)
        _run([pt, "label", "--data", str(world), "--layout", "kitti-object", "--out", str(work / "obj_nogom"),
              "--plot-preset", "no_gom"], log)
        _run([pt, "label", "--data", str(world), "--layout", "kitti-object", "--out", str(work / "obj_shape"),
              "--plot-preset", "shape_cue"], log)
        clip = (shared / "kitti_raw_clip") if shared else None
        if clip is not None and clip.is_dir():
            boxes = work / "real_boxes_in"
            if lidar_boxes is not None:
                # Open3D's threaded RANSAC / DBSCAN in the LiDAR clustering can differ from run to run:
                # reuse another run's boxes to compare the labeler alone
                shutil.copytree(lidar_boxes, boxes, dirs_exist_ok=True)
            else:
                _lidar_boxes(clip, boxes, py, log)
            _run([pt, "label", "--data", str(clip), "--layout", "kitti-raw", "--out", str(work / "real_boxes"),
                  "--segmenter", "boxes", "--boxes", str(boxes), "--depth", "lidar", "--tracker", "flow",
                  "--pictures"], log)
            _run([pt, "label", "--data", str(clip), "--layout", "kitti-raw", "--out", str(work / "real_none"),
                  "--segmenter", "none", "--depth", "lidar", "--tracker", "flow"], log)
        else:
            log.write(f"real clip not found under {shared}: skipped\n")
        if not skip_demo:
            _run([pt, "demo", "--quick", "--out", str(work / "demo")], log)


def compare(a: dict[str, str], b: dict[str, str]) -> int:
    only_a = sorted(set(a) - set(b))
    only_b = sorted(set(b) - set(a))
    diff = sorted(k for k in set(a) & set(b) if a[k] != b[k])
    for name, rows in (("only in the first", only_a), ("only in the second", only_b), ("different", diff)):
        for r in rows[:50]:
            print(f"{name}: {r}")
        if len(rows) > 50:
            print(f"{name}: ... {len(rows) - 50} more")
    same = len(set(a) & set(b)) - len(diff)
    print(f"{same} identical, {len(diff)} different, {len(only_a)} only in the first, {len(only_b)} only in the second")
    return 0 if not (only_a or only_b or diff) else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, help="work folder (outputs are kept there)")
    ap.add_argument("--manifest", type=Path, help="write the manifest JSON here")
    ap.add_argument("--skip-demo", action="store_true")
    ap.add_argument("--shared", type=Path, default=Path(os.environ.get(
        "PLOT_TRAIN_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")))
    ap.add_argument("--lidar-boxes", type=Path, default=None,
                    help="copy the real clip's LiDAR-cluster 2D boxes from this folder (a previous run's "
                         "real_boxes_in) instead of computing them")
    ap.add_argument("--compare", nargs=2, type=Path, metavar=("OLD", "NEW"), help="compare two manifests")
    args = ap.parse_args()
    if args.compare:
        return compare(*(json.loads(p.read_text()) for p in args.compare))
    if not args.work or not args.manifest:
        ap.error("--work and --manifest are needed (or --compare OLD NEW)")
    work = args.work.resolve()
    run_all(work, args.skip_demo, args.shared, args.lidar_boxes)
    m = manifest(work)
    args.manifest.write_text(json.dumps(m, indent=1, sort_keys=True))
    print(f"{len(m)} files fingerprinted under {work} -> {args.manifest}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
