"""``plot-train view``: a Rerun recording of a finished ``plot-train label`` run, without relabeling.

    plot-train view RUN_DIR --out FILE.rrd [--data DIR] [--limit K]

What it reads of RUN_DIR (every file ``plot-train label`` writes; nothing is recomputed):
    windows/<window>.json        the finished windows, their frames and ``cam_to_ref`` (poses in the
                                 window's reference camera) and the labeler's log lines
    label files + sidecars       boxes per frame; track ids, motion state and flags from the sidecar;
                                 the sidecar's provenance gives the layout, the data folder and the
                                 window size the run used
    clouds/<window>_tNNN.ply     fused object clouds (runs with --pictures)
    tracks/<window>.npz          point tracks (runs with --segmenter none; all of them background)
Images and K are read again from the run's data folder, as the provenance records it (the ``--data``
of the label run, relative to the folder it ran in); ``--data`` overrides it. Ground truth is drawn
where that folder has it (see plot_train.plot.rerun_recording.truth_for_window).

Not written by a label run, so not in its view: instance masks, depth maps, and the tracks of runs
with a segmenter (``plot-train label --rerun`` records those live). For kitti-object runs only the
keyframe's labels are written, so only the keyframe has boxes.

A PLY cloud is in the camera of its track's fusion reference frame, which the run writes in the
window marker ("cloud_refs": track id -> window index). Runs from before that key are placed by
inference: with the pose of the frame t where the cloud best meets its track's box (the distance
between the cloud's median moved by cam_to_ref[t] and the box centre of frame t, or of the nearest
frame with a box, in the reference frame; exact where the box was fitted to that cloud, ambiguous
once projected boxes fill the frames without a detection).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``plot-train view`` (cheap: no heavy imports)."""
    parser.add_argument("run_dir", metavar="RUN_DIR", help="the --out folder of a plot-train label run")
    parser.add_argument("--out", required=True, metavar="FILE.rrd", help="the recording to write")
    parser.add_argument("--data", default=None, metavar="DIR",
                        help="the run's dataset folder (default: the one its sidecars' provenance records)")
    parser.add_argument("--limit", type=int, default=None, help="at most this many windows")


def run(args: argparse.Namespace) -> int:
    from plot_train.plot.rerun_recording import open_recorder

    run_dir = Path(args.run_dir)
    markers = {p.stem: p for p in sorted((run_dir / "windows").glob("*.json"))}
    if not markers:
        raise SystemExit(f"plot-train view: {run_dir}/windows holds no finished window: not a plot-train label "
                         f"output folder, or no window finished")
    prov = run_provenance(run_dir)
    data = Path(args.data) if args.data else Path(prov.get("data", ""))
    if not args.data and not (prov.get("data") and data.exists()):
        raise SystemExit(f"plot-train view: the run's data folder {str(data)!r} (sidecar provenance 'data') is not "
                         f"found from here: pass --data DIR")
    if not data.exists():
        raise SystemExit(f"plot-train view: --data {data} does not exist")
    layout = prov.get("layout")
    size = int((prov.get("plot_config") or {}).get("window", 20))
    jobs = [j for j in run_jobs(layout, data, size, run_dir) if j.name in markers]
    if args.limit is not None:
        jobs = jobs[: args.limit]
    recorder = open_recorder(args.out, truth_data=data)
    for job in jobs:
        recorder.log_record(record_from_run(run_dir, job, markers[job.name], data))
    path = recorder.close()
    print(f"plot-train view: {len(jobs)} windows, {recorder.frames_logged} frames -> {path} "
          f"(open it with: rerun {path})", file=sys.stderr)
    return 0


def run_provenance(run_dir: Path) -> dict:
    """The provenance of a run's label files (layout, data, plot_config, perception), from the first sidecar.

    Raises SystemExit when no sidecar records one.
    """
    from plot_train.data.kitti.sidecar import read_sidecar

    for side in sorted(run_dir.rglob("label_2/*.json")):
        prov = (read_sidecar(side.with_suffix(".txt")) or {}).get("provenance")
        if isinstance(prov, dict) and prov.get("layout"):
            return prov
    raise SystemExit(f"plot-train view: no label sidecar under {run_dir} records the run's provenance "
                     f"(layout, data): not a plot-train label output folder")


def run_jobs(layout: str, data: Path, size: int, run_dir: Path) -> list:
    """The label run's windows (WindowTasks; their ``label_dir`` is relative to ``run_dir``), planned as
    ``plot-train label`` plans them."""
    from plot_train.plot.command_layouts import plan_windows

    args = argparse.Namespace(data=str(data), layout=layout, sequences=None, split=None, raw=None, mapping=None,
                              image_set=None, intrinsics=None, k_file=None, fps=None)
    return plan_windows(args, size).tasks


def record_from_run(run_dir: Path, job, marker: Path, data: Path):
    """The offline feed: a WindowRecord of one finished window of a run (module docstring). Labels are
    read from label_2's frame back into the image's camera (``Frame.rect_to_cam_offset``), where
    ``cam_to_ref``, the clouds and the live feed's labels are."""
    from plot_train.data.kitti.labels import from_label_frame
    from plot_train.plot.rerun_recording import WindowRecord, truth_for_window

    info = json.loads(marker.read_text())
    window = job.load()
    T = len(window.frames)
    cam_to_ref = np.asarray(info.get("cam_to_ref"), np.float64)
    if cam_to_ref.shape != (T, 4, 4):
        raise ValueError(f"{marker}: 'cam_to_ref' is {cam_to_ref.shape}, the window has {T} frames")
    objects, track_ids, motion, flags = ([[] for _ in range(T)] for _ in range(4))
    names = job.frame_names if job.kind == "sequence" else [None] * T
    if job.kind == "keyframe":
        names[window.keyframe] = job.frame_names[0]
    for t, name in enumerate(names):
        if name is not None:
            objects[t], track_ids[t], motion[t], flags[t] = read_labels(run_dir / job.label_dir / f"{name}.txt")
            objects[t] = from_label_frame(objects[t], window.frames[t].rect_to_cam_offset)
    key = job.frame_names[0] if job.kind == "keyframe" else None
    tracks = read_tracks(run_dir / "tracks" / f"{job.name}.npz", T)
    return WindowRecord(
        name=job.name, sequence=window.sequence, frame_names=[f"{f.key[1]:06d}" for f in window.frames],
        K=np.asarray(window.frames[0].K, np.float64), cam_to_ref=cam_to_ref, images=[f.image for f in window.frames],
        objects=objects, track_ids=track_ids, motion=motion, flags=flags, truth=truth_for_window(data, window, key),
        clouds=read_clouds(run_dir / "clouds", job.name, objects, track_ids, cam_to_ref,
                           {int(k): int(v) for k, v in info.get("cloud_refs", {}).items()}), tracks=tracks,
        background=np.arange(tracks.tracks.shape[1]) if tracks is not None else None,
        keyframe=window.keyframe, log=list(info.get("log", [])))


def read_labels(path: Path) -> tuple[list, list[int], list[str], list[list[str]]]:
    """(objects, track ids, motion, flags) of a label file and its sidecar; empty when there is no file."""
    from plot_train.data.kitti.labels import read_label_file
    from plot_train.data.kitti.sidecar import read_sidecar, sidecar_path

    if not path.is_file():
        return [], [], [], []
    objs = read_label_file(path)
    side = read_sidecar(path) or {}
    n = len(objs)
    ids = side.get("track_ids", [-1] * n)
    motion = side.get("motion", [""] * n)
    flags = side.get("flags", [[] for _ in range(n)])
    for field_name, values in (("track_ids", ids), ("motion", motion), ("flags", flags)):
        if len(values) != n:
            raise ValueError(f"{sidecar_path(path)}: '{field_name}' has {len(values)} entries for {n} label lines")
    return objs, [int(i) for i in ids], [str(m) for m in motion], [list(f) for f in flags]


def read_tracks(path: Path, frames: int):
    """The point tracks of a ``--segmenter none`` window (tracks/<window>.npz), or None when there are none."""
    from plot_train.perception.protocols import Tracks

    if not path.is_file():
        return None
    with np.load(path) as z:
        tracks = Tracks(z["tracks"], z["visibility"].astype(bool), z["queries"])
    if tracks.tracks.shape[0] != frames or tracks.visibility.shape != tracks.tracks.shape[:2]:
        raise ValueError(f"{path}: 'tracks' {tracks.tracks.shape} / 'visibility' {tracks.visibility.shape} do not "
                         f"fit the window's {frames} frames")
    return tracks


def read_clouds(folder: Path, window: str, objects, track_ids, cam_to_ref,
                refs: dict[int, int] | None = None) -> dict[int, tuple[int, np.ndarray]]:
    """Track id -> (reference index, points) of a window's PLY clouds: the index the run wrote in the
    window marker (``refs``, "cloud_refs"), else inferred from the boxes (module docstring on placement)."""
    if not folder.is_dir():
        return {}
    import open3d as o3d

    pattern = re.compile(re.escape(window) + r"_t(\d+)\.ply")
    out = {}
    for path in sorted(folder.iterdir()):
        m = pattern.fullmatch(path.name)
        if m is None:
            continue
        tid = int(m.group(1))
        points = np.asarray(o3d.io.read_point_cloud(str(path)).points, np.float64)
        ref = (refs or {}).get(tid)
        if ref is None or not 0 <= ref < len(cam_to_ref):
            ref = cloud_reference(points, tid, objects, track_ids, cam_to_ref)
        if ref is not None:
            out[tid] = (ref, points)
    return out


def cloud_reference(points: np.ndarray, track_id: int, objects, track_ids, cam_to_ref) -> int | None:
    """The window index whose camera a track's fused cloud is taken to be in (module docstring), or None
    when the track has no box in the window (the cloud cannot be placed) or the cloud is empty.

    For each frame t the cloud is moved by cam_to_ref[t] into the reference frame and compared with the
    track's box of frame t (or of the nearest frame with a box): the frame with the largest share of
    points inside that box (BOX_MARGIN m wider) wins, ties going to the smaller distance between the
    cloud's median and the box centre.
    """
    from plot_train.geometry.boxes import bottom_to_center
    from plot_train.geometry.rotations import yaw_to_matrix
    from plot_train.geometry.transforms import invert_transform, transform_points

    boxed = {t: objs[ids.index(track_id)] for t, (objs, ids) in enumerate(zip(objects, track_ids)) if track_id in ids}
    if not boxed or len(points) == 0:
        return None
    ranks = []
    for t in range(len(cam_to_ref)):
        s = min(boxed, key=lambda b: (abs(b - t), b))
        box = boxed[s]
        in_s = transform_points(invert_transform(cam_to_ref[s]) @ cam_to_ref[t], points)  # camera s
        local = (in_s - box.location) @ yaw_to_matrix(box.ry)  # object frame: R_y^T (p - location)
        h, w, length = box.dims + BOX_MARGIN
        inside = ((np.abs(local[:, 0]) <= length / 2) & (local[:, 1] <= BOX_MARGIN) & (local[:, 1] >= -h)
                  & (np.abs(local[:, 2]) <= w / 2)).mean()
        gap = np.linalg.norm(np.median(in_s, 0) - bottom_to_center(box.location, box.dims))
        ranks.append((-float(inside), float(gap), t))
    return min(ranks)[2]


BOX_MARGIN = 0.1  # m: a point this far outside a fitted box still counts as on the object (robust extents)
