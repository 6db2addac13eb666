"""Score PLOT's 3D labels and camera motion on the real KITTI raw clip against KITTI's own ground truth
(issue 14, item 2: the measuring tool).

    OMP_NUM_THREADS=2 .venv/bin/python tools/bench_real_labels.py --work /tmp/real_labels [--frames N]

What one run does (every labeler call goes through the ``plot-train`` command line, as a user runs it):
    1. Box sources, each written as per-frame KITTI ``label_2`` files for ``--segmenter boxes --boxes DIR``:
       ``lidar``: the 2D boxes of the Velodyne vehicle clusters of every frame
       (``lidar_odometry.lidar_reference_trajectory(seq, remove_vehicles=True)`` and ``write_lidar_boxes``,
       as tools/snapshot_outputs.py makes them: RANSAC ground plane, DBSCAN clusters of the points 0.25-4.5 m
       above it, kept when vehicle-sized (footprint 1.5-18 x 0.8-4 m, top 0.9-4.5 m), each cluster's
       points projected with P_rect_02 and boxed; boxes under 8 px dropped; class Car);
       ``gt``: the ground-truth 2D boxes (Car / Van / Truck) of the labeled frames alone, written as class
       ``Car`` (PlotConfig's default prompts are Car and Pedestrian: a ``Van`` box would be dropped), and
       no file for the other frames (``--empty-box-files``: an empty file), so PLOT's tracker spreads the
       masks to them. Then ``plot-train label --layout kitti-raw --segmenter boxes --boxes DIR --depth
       lidar --tracker flow`` per source.
    2. Scores at the labeled frames (raw 7 / 14 / 21 / 31 = object 001497 / 004587 / 001206 / 001966,
       found through the devkit mapping; labels read from ``label_2.tar.gz`` with tarfile): labels of
       a vehicle class matched to the Car / Van / Truck ground truth by Hungarian assignment on BEV
       IoU (a pair with no BEV overlap is allowed when the centres are within ``--match-gate`` m);
       per object BEV and 3D IoU, centre error, heading error (wrapped; flipped when over 90 deg),
       relative size error; recall at 3D IoU 0.5 and 0.3 for moderate (truncation <= 0.5,
       occlusion <= 1, 2D height >= 25 px) and all objects. Scored as written, and beside it with
       the labels moved by the P2 offset into camera 2's own frame (+t_2: what PLOT wrote before
       issue 14 item 1, so that row reproduces the older runs' "as written" figures).
       ``plot-train evaluate --classes Car`` (KITTI AP R40) of the labeled frames.
    3. Camera motion: a LiDAR reference this tool computes with Open3D point-to-plane ICP, vehicle
       clusters removed, each keyframe (every ``--keyframe-every`` frames) registered to the previous
       keyframe and the frames between to their keyframe; checked against the ego travel that the
       parked vehicles' ground truth gives between two labeled frames; the label runs' poses
       (``OUT/poses/<drive>.txt``) scored against it (ATE SE(3)-aligned and unaligned, % of path).
    4. Pictures under ``WORK/pictures``: BEV of ground truth vs labels per source, and each labeled
       image with the projected 3D boxes (both projected with the full P_rect_02, as a label_2 reader does).
    5. Markdown tables on stdout and ``WORK/results.json``.

Frames: KITTI ``label_2`` is in rectified camera 0's frame, and so is what PLOT writes (it reasons in
camera 2's own frame, rectified camera 0 + t_2, t_2 = K^-1 P_rect_02[:, 3], x ~ 0.06 m, and subtracts
t_2 on the way out). Poses: cam_t -> cam_0 of camera 2 (KITTI odometry rows). Method and figures:
docs/bench/real_labels.md.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tarfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

DATE = "2011_09_26"
DRIVE = "2011_09_26_drive_0052_sync"
VEHICLES = ("Car", "Van", "Truck")
RECALL_IOUS = (0.5, 0.3)
SOURCES = ("lidar", "gt")


@dataclass(frozen=True)
class ModerateRule:
    """Issue 14's "moderate": truncation <= 0.5, occlusion <= 1, 2D height >= 25 px (full resolution).
    (The devkit's Moderate caps truncation at 0.3; on this clip both rules pick the same 20 boxes.)"""

    max_truncation: float = 0.5
    max_occlusion: int = 1
    min_height_px: float = 25.0

    def holds(self, obj) -> bool:
        height = float(obj.bbox[3] - obj.bbox[1])
        return obj.truncated <= self.max_truncation and obj.occluded <= self.max_occlusion and \
            height >= self.min_height_px


# ---------------------------------------------------------------------------------- ground truth
@dataclass(frozen=True)
class GroundTruthFrame:
    """One KITTI object training frame of the drive: raw frame index, object id ('001497'), the label
    file's text (DontCare lines included) and its objects (rectified camera 0 frame)."""

    raw_index: int
    object_id: str
    text: str
    objects: list = field(default_factory=list)

    def vehicles(self) -> list:
        """The Car / Van / Truck objects, in file order."""
        return [o for o in self.objects if o.type in VEHICLES]


def _require(path: Path, what: str) -> Path:
    if not Path(path).is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    return Path(path)


def object_frames_of_drive(mapping_dir: str | os.PathLike, drive: str = DRIVE, date: str = DATE) -> dict[int, str]:
    """{raw frame index: object id (6 digits)} of the drive's frames that are KITTI object training frames.

    Devkit mapping: ``train_rand.txt`` holds, for object index i (0-based), a 1-based line number of
    ``train_mapping.txt``, whose lines are ``DATE DRIVE RAW_FRAME``. Errors name the file and line.
    """
    rand_path = _require(Path(mapping_dir) / "train_rand.txt", "devkit mapping file")
    map_path = _require(Path(mapping_dir) / "train_mapping.txt", "devkit mapping file")
    try:
        rand = [int(v) for v in rand_path.read_text().replace("\n", ",").split(",") if v.strip()]
    except ValueError as exc:
        raise ValueError(f"{rand_path}: not a comma-separated list of line numbers ({exc})") from None
    lines = map_path.read_text().splitlines()
    out = {}
    for obj_index, line_no in enumerate(rand):
        if not 1 <= line_no <= len(lines):
            raise ValueError(f"{rand_path}: entry {obj_index} points at line {line_no} of {map_path} "
                             f"({len(lines)} lines)")
        parts = lines[line_no - 1].split()
        if len(parts) != 3:
            raise ValueError(f"{map_path}, line {line_no}: expected 'DATE DRIVE FRAME', got {lines[line_no - 1]!r}")
        if parts[0] == date and parts[1] == drive:
            out[int(parts[2])] = f"{obj_index:06d}"
    return dict(sorted(out.items()))


def read_tar_labels(tar_path: str | os.PathLike, object_ids) -> dict[str, tuple[str, list]]:
    """{object id: (file text, KittiObjects)} of ``label_2/<id>.txt`` members of a KITTI labels tarball,
    read in memory (nothing is extracted). Errors name the tarball, the member and the line."""
    from plot_train.data.kitti.labels import parse_label_line

    tar_path = _require(Path(tar_path), "KITTI labels tarball")
    out = {}
    with tarfile.open(tar_path) as tar:
        by_stem = {Path(m.name).stem: m for m in tar.getmembers() if m.isfile() and m.name.endswith(".txt")}
        for oid in object_ids:
            member = by_stem.get(str(oid))
            if member is None:
                raise KeyError(f"{tar_path}: no member {oid}.txt")
            text = tar.extractfile(member).read().decode()
            where = f"{tar_path}:{member.name}"
            objs = [parse_label_line(line, where, n) for n, line in enumerate(text.splitlines(), 1) if line.strip()]
            out[str(oid)] = (text, objs)
    return out


def load_ground_truth(paths, frames_in_clip) -> list[GroundTruthFrame]:
    """The labeled frames of the drive that the clip holds (raw indices in ``frames_in_clip``)."""
    mapping = object_frames_of_drive(paths.mapping, paths.drive)
    in_clip = {int(f) for f in frames_in_clip}
    wanted = {raw: oid for raw, oid in mapping.items() if raw in in_clip}
    labels = read_tar_labels(paths.labels_tar, wanted.values())
    return [GroundTruthFrame(raw, oid, *labels[oid]) for raw, oid in wanted.items()]


def p2_offset_m(day_dir: str | os.PathLike, camera: int = 2) -> np.ndarray:
    """(3,) t_c = K^-1 P_rect_0c[:, 3] metres: rectified camera 0 -> camera c's own frame is x + t_c.
    Read from the day's ``calib_cam_to_cam.txt`` (errors name the file and the field)."""
    from plot_train.data.loaders.calib import read_raw_calib

    return np.asarray(read_raw_calib(day_dir, camera=camera).rect_to_cam_offset, np.float64)


# ---------------------------------------------------------------------------------- the clip
@dataclass(frozen=True)
class BenchPaths:
    """Inputs: the KITTI raw clip (DATE folder or drive), the labels tarball, the devkit mapping folder,
    the raw drive's name (the clip's folder is named otherwise), and the work folder."""

    clip: Path
    labels_tar: Path
    mapping: Path
    drive: str
    work: Path


def load_clip(clip: str | os.PathLike, frames: int | None = None):
    """The clip's FrameSequence (camera 2), cut to its first ``frames``; every frame must have its scan.

    Raises FileNotFoundError naming the missing calibration file or Velodyne scan."""
    from plot_train.data.loaders.kitti_raw import load_kitti_raw

    seq = load_kitti_raw(clip)[0]
    if frames is not None:
        if not 1 <= frames <= len(seq):
            raise ValueError(f"--frames {frames}: the clip {seq.name} has {len(seq)} frames")
        seq.records = seq.records[:frames]
    drive = Path(seq.meta["drive_dir"])
    for rec in seq.records:
        if rec.lidar_path is None:
            raise FileNotFoundError(f"Velodyne scan not found: {drive / 'velodyne_points' / 'data'}"
                                    f"/{rec.key[1]:010d}.bin (frame {rec.key[1]})")
    return seq


def clip_view(seq, out: Path) -> Path:
    """A KITTI raw tree under ``out`` of symbolic links to the sequence's frames and the day's
    calibration (so ``plot-train label`` sees only the first --frames frames). Returns its DATE folder."""
    drive = Path(seq.meta["drive_dir"])
    day = out / drive.parent.name
    shutil.rmtree(day, ignore_errors=True)
    for name in ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt", "calib_imu_to_velo.txt"):
        if (drive.parent / name).is_file():
            day.mkdir(parents=True, exist_ok=True)
            (day / name).symlink_to((drive.parent / name).resolve())
    for rec in seq.records:
        for src, sub in ((Path(rec.image_path), "image_02/data"), (Path(rec.lidar_path), "velodyne_points/data")):
            dst = day / drive.name / sub / src.name
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.symlink_to(src.resolve())
    return day


# ---------------------------------------------------------------------------------- box sources
def write_cluster_boxes(seq, out_dir: Path) -> dict:
    """The ``lidar`` source: 2D boxes of the Velodyne vehicle clusters of every frame, written under
    ``out_dir/<drive>/`` (label_2 style, class Car). Returns ``lidar_reference_trajectory``'s dict
    (its ``poses`` are the chained frame-to-frame ICP, kept as a comparison)."""
    from plot_train.data.loaders.lidar_odometry import lidar_reference_trajectory, write_lidar_boxes

    ref = lidar_reference_trajectory(seq, remove_vehicles=True)
    write_lidar_boxes(ref, seq, out_dir / seq.name)
    return ref


def write_gt_boxes(seq, gt_frames: list[GroundTruthFrame], out_dir: Path, empty_other_frames: bool) -> list[Path]:
    """The ``gt`` source: the ground-truth Car / Van / Truck 2D boxes of the labeled frames, class Car,
    score 1, in ``out_dir/<drive>/<raw index 10 digits>.txt``; the other frames get no file (or an
    empty one with ``empty_other_frames``). Returns the files written."""
    from plot_train.data.kitti.labels import write_label_file
    from plot_train.data.kitti.objects import KittiObject

    folder = out_dir / seq.name
    by_raw = {g.raw_index: g for g in gt_frames}
    written = []
    for rec in seq.records:
        raw = int(rec.key[1])
        if raw not in by_raw and not empty_other_frames:
            continue
        objs = [KittiObject(type="Car", bbox=o.bbox, score=1.0) for o in by_raw[raw].vehicles()] \
            if raw in by_raw else []
        path = folder / f"{raw:010d}.txt"
        write_label_file(path, objs)
        written.append(path)
    return written


# ---------------------------------------------------------------------------------- the command line
def plot_train_exe() -> str:
    """The ``plot-train`` script beside this interpreter (the venv's)."""
    exe = Path(sys.executable).parent / "plot-train"
    return str(exe) if exe.is_file() else "plot-train"


def run_command(cmd: list[str], log_path: Path) -> float:
    """Run ``cmd`` with stdout and stderr into ``log_path``; SystemExit naming the command and the log
    when it fails. Returns the wall-clock seconds."""
    log_path.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with open(log_path, "w") as log:
        log.write("$ " + " ".join(cmd) + "\n")
        log.flush()
        res = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT)
    if res.returncode != 0:
        tail = "".join(log_path.read_text().splitlines(keepends=True)[-15:])
        raise SystemExit(f"failed ({res.returncode}): {' '.join(cmd)}\n--- {log_path} (last lines)\n{tail}")
    return time.perf_counter() - t0


def label_command(data: Path, boxes: Path, out: Path, config: Path | None = None) -> list[str]:
    """The issue's labeler run: kitti-raw layout, given boxes, LiDAR depth, DIS flow tracker; ``config``
    (a ``plot-train label --config`` YAML of PlotConfig keys) switches labeler mechanisms on or off."""
    cmd = [plot_train_exe(), "label", "--data", str(data), "--layout", "kitti-raw", "--segmenter", "boxes",
           "--boxes", str(boxes), "--depth", "lidar", "--tracker", "flow", "--out", str(out)]
    return cmd + (["--config", str(config)] if config is not None else [])


def run_label(data: Path, boxes: Path, out: Path, config: Path | None = None) -> float:
    """Label the clip into a fresh ``out`` (a finished window is never redone, so stale ones go first)."""
    shutil.rmtree(out, ignore_errors=True)
    return run_command(label_command(data, boxes, out, config), out.parent / f"{out.name}.log")


def read_run_labels(out: Path, seq_name: str, raw_index: int) -> tuple[list, dict]:
    """Labels (KittiObjects as written) and sidecar of one frame of a ``plot-train label`` run."""
    from plot_train.data.kitti.labels import read_label_file
    from plot_train.data.kitti.sidecar import read_sidecar

    path = out / seq_name / "label_2" / f"{raw_index:06d}.txt"
    return read_label_file(path), (read_sidecar(path) or {})


def run_evaluate(gt_frames: list[GroundTruthFrame], label_dir: Path, work: Path) -> dict:
    """``plot-train evaluate --classes Car --iou 0.5 0.3`` of the labeled frames (ground truth as in
    the tarball, DontCare included; files named by raw index). Returns its JSON (percent)."""
    from plot_train.data.atomic import atomic_write_text

    gt_dir, pred_dir = work / "gt", work / "pred"
    for d in (gt_dir, pred_dir):
        shutil.rmtree(d, ignore_errors=True)
        d.mkdir(parents=True)
    for g in gt_frames:
        atomic_write_text(gt_dir / f"{g.raw_index:06d}.txt", g.text)
        src = label_dir / f"{g.raw_index:06d}.txt"
        if src.is_file():
            shutil.copyfile(src, pred_dir / src.name)
    out_json = work / "evaluate.json"
    run_command([plot_train_exe(), "evaluate", "--gt", str(gt_dir), "--pred", str(pred_dir), "--classes", "Car",
                 "--iou", "0.5", "0.3", "--default-score", "1", "--json", str(out_json)], work / "evaluate.log")
    return json.loads(out_json.read_text())


# ---------------------------------------------------------------------------------- scoring
@dataclass(frozen=True)
class ObjectScore:
    """One ground-truth vehicle at a labeled frame and the label matched to it (None: missed).

    Distances in metres (KITTI rectified camera frame), angles in degrees. ``centre_error_m``: between
    the geometric box centres; ``heading_error_deg``: |wrap(ry_label - ry_gt)| in [0, 180], ``flipped``
    when above 90; ``size_error``: mean over (h, w, l) of |label - gt| / gt. ``motion`` / ``flags``:
    the label's sidecar entries (e.g. "size_prior_axis")."""

    frame: int
    gt_index: int
    gt_type: str
    moderate: bool
    distance_m: float
    label_index: int | None = None
    bev_iou: float = 0.0
    iou_3d: float = 0.0
    centre_error_m: float = float("nan")
    heading_error_deg: float = float("nan")
    flipped: bool = False
    size_error: float = float("nan")
    motion: str = ""
    flags: tuple = ()
    oracle_iou_3d: dict = field(default_factory=dict)


def heading_error_deg(ry_label: float, ry_gt: float) -> tuple[float, bool]:
    """(|wrap(ry_label - ry_gt)| in degrees [0, 180], whether it is over 90: a 180-degree flip)."""
    from plot_train.geometry.rotations import wrap_angle

    err = abs(float(np.degrees(wrap_angle(float(ry_label) - float(ry_gt)))))
    return err, err > 90.0


def centre_error_m(label7: np.ndarray, gt7: np.ndarray) -> float:
    """Distance (m) between the geometric centres of two box7 rows (bottom centre + h / 2 up)."""
    from plot_train.geometry.boxes import bottom_to_center

    a = bottom_to_center(np.asarray(label7[:3], float), np.asarray(label7[3:6], float))
    b = bottom_to_center(np.asarray(gt7[:3], float), np.asarray(gt7[3:6], float))
    return float(np.linalg.norm(a - b))


def relative_size_error(label_dims, gt_dims) -> float:
    """Mean over (h, w, l) of |label - gt| / gt."""
    lab, gt = np.asarray(label_dims, float), np.asarray(gt_dims, float)
    return float(np.mean(np.abs(lab - gt) / gt))


def match_boxes(gt7: np.ndarray, label7: np.ndarray, gate_m: float = 2.0) -> list[tuple[int, int]]:
    """Hungarian assignment of labels to ground truth maximising the summed BEV IoU (scipy).

    A pair may match when its BEV IoU is > 0, or, with no overlap, when the BEV centre distance is
    within ``gate_m`` (a label pushed off its object still counts as that object's, with IoU 0);
    such pairs rank below every overlapping one. Returns (gt index, label index) pairs, by gt index.
    """
    from scipy.optimize import linear_sum_assignment

    from plot_train.geometry.iou import iou_bev

    gt7, label7 = np.asarray(gt7, float).reshape(-1, 7), np.asarray(label7, float).reshape(-1, 7)
    if not len(gt7) or not len(label7):
        return []
    iou = iou_bev(gt7, label7)
    dist = np.hypot(gt7[:, None, 0] - label7[None, :, 0], gt7[:, None, 2] - label7[None, :, 2])
    allowed = (iou > 0) | (dist <= gate_m)
    # Overlap first (cost -iou); a gated no-overlap pair costs a little less than nothing.
    cost = np.where(iou > 0, -iou, -1e-3 * (1.0 - dist / max(gate_m, 1e-9)) - 1e-6)
    cost = np.where(allowed, cost, 1.0)
    rows, cols = linear_sum_assignment(cost)
    return sorted((int(i), int(j)) for i, j in zip(rows, cols) if allowed[i, j])


def oracle_ious(label7: np.ndarray, gt7: np.ndarray, camera_centre: np.ndarray) -> dict:
    """3D IoU of a matched label with its ground truth after each substitution of
    :mod:`plot_train.eval.error_analysis` (one attribute from the ground truth; rays from
    ``camera_centre``, camera 2's centre in the rectified frame, metres)."""
    from plot_train.data.kitti.labels import box7_to_objects, objects_to_box7
    from plot_train.eval.error_analysis import SUBSTITUTIONS, substitute
    from plot_train.geometry.iou import iou_3d as iou3d_fn

    lab, g = box7_to_objects(np.stack([label7, gt7]), ["Car", "Car"])
    return {sub: float(iou3d_fn(gt7[None], objects_to_box7([substitute(lab, g, sub, camera_centre)]))[0, 0])
            for sub in SUBSTITUTIONS}


def score_frame(gt: GroundTruthFrame, labels: list, sidecar: dict | None = None,
                shift: np.ndarray | None = None, rule: ModerateRule = ModerateRule(),
                gate_m: float = 2.0, camera_centre: np.ndarray | None = None) -> list[ObjectScore]:
    """Scores of every ground-truth vehicle of one frame against the frame's vehicle labels.

    ``shift`` (3,) metres is subtracted from the label locations first (minus the P2 offset: rectified
    camera 0 -> camera 2's own frame); ``sidecar`` (of the label file) gives motion and flags;
    ``camera_centre`` (rectified frame, metres; default the origin) starts the rays of the
    oracle IoUs (:func:`oracle_ious`)."""
    from plot_train.data.kitti.labels import objects_to_box7
    from plot_train.geometry.iou import iou_3d as iou3d_fn
    from plot_train.geometry.iou import iou_bev

    sidecar = sidecar or {}
    veh = gt.vehicles()
    lab_idx = [j for j, o in enumerate(labels) if o.type in VEHICLES]
    g7 = objects_to_box7(veh)
    l7 = objects_to_box7([labels[j] for j in lab_idx])
    if shift is not None and len(l7):
        l7[:, :3] -= np.asarray(shift, float)
    pairs = dict(match_boxes(g7, l7, gate_m))
    out = []
    for i, o in enumerate(veh):
        base = dict(frame=gt.raw_index, gt_index=i, gt_type=o.type, moderate=rule.holds(o),
                    distance_m=float(np.hypot(o.location[0], o.location[2])))
        if i not in pairs:
            out.append(ObjectScore(**base))
            continue
        j = pairs[i]
        head, flip = heading_error_deg(l7[j, 6], g7[i, 6])
        k = lab_idx[j]
        out.append(ObjectScore(
            **base, label_index=k, bev_iou=float(iou_bev(g7[i:i + 1], l7[j:j + 1])[0, 0]),
            iou_3d=float(iou3d_fn(g7[i:i + 1], l7[j:j + 1])[0, 0]), centre_error_m=centre_error_m(l7[j], g7[i]),
            heading_error_deg=head, flipped=flip, size_error=relative_size_error(l7[j, 3:6], g7[i, 3:6]),
            motion=str((sidecar.get("motion") or [""] * (k + 1))[k]),
            flags=tuple((sidecar.get("flags") or [[]] * (k + 1))[k]),
            oracle_iou_3d=oracle_ious(l7[j], g7[i], np.zeros(3) if camera_centre is None else camera_centre)))
    return out


@dataclass(frozen=True)
class Summary:
    """Recall at 3D IoU thresholds and medians over the matched objects of a set of scores."""

    n: int
    matched: int
    recall: dict
    median_bev_iou: float
    median_iou_3d: float
    median_centre_error_m: float
    median_heading_error_deg: float
    flipped: int
    median_size_error: float
    size_prior_boxes: int
    oracle_recall: dict = field(default_factory=dict)


def summarise(scores: list[ObjectScore], ious=RECALL_IOUS) -> Summary:
    """Recall = share of the ground truth whose matched label reaches 3D IoU >= t; medians over matched
    objects (IoU medians over all, missed = 0)."""
    from plot_train.eval.error_analysis import SUBSTITUTIONS

    m = [s for s in scores if s.label_index is not None]

    def med(vals):
        return float(np.median(vals)) if len(vals) else float("nan")

    return Summary(
        n=len(scores), matched=len(m),
        recall={f"{t:g}": (sum(s.iou_3d >= t for s in scores) / len(scores) if scores else float("nan")) for t in ious},
        median_bev_iou=med([s.bev_iou for s in scores]), median_iou_3d=med([s.iou_3d for s in scores]),
        median_centre_error_m=med([s.centre_error_m for s in m]),
        median_heading_error_deg=med([s.heading_error_deg for s in m]), flipped=sum(s.flipped for s in m),
        median_size_error=med([s.size_error for s in m]),
        size_prior_boxes=sum(any(f.startswith("size_prior") for f in s.flags) for s in m),
        oracle_recall={sub: {f"{t:g}": sum(s.oracle_iou_3d.get(sub, 0.0) >= t for s in scores) / len(scores)
                             for t in ious} for sub in SUBSTITUTIONS} if scores else {})


# ---------------------------------------------------------------------------------- LiDAR reference
@dataclass(frozen=True)
class KeyframeIcpConfig:
    """Keyframe ICP reference: a keyframe every ``keyframe_every`` frames; Open3D point-to-plane ICP on
    scans voxel-downsampled to ``voxel`` m (normals within ``normal_radius`` m, 30 neighbours), run
    once per entry of ``max_corr`` (correspondences within that many m: coarse to fine), at most
    ``iterations`` each; points nearer than ``min_range`` m (horizontal) to the sensor left out.
    Chosen on this clip against the parked vehicles (docs/bench/real_labels.md): one stage at 1 m
    ends 0.1 m further from them, 3-frame keyframes drift short by 0.3 m."""

    keyframe_every: int = 5
    voxel: float = 0.2
    normal_radius: float = 0.8
    max_corr: tuple = (1.0, 0.5)
    iterations: int = 60
    min_range: float = 2.0


@dataclass
class IcpReference:
    """(T, 4, 4) poses velo_t -> velo_0; per frame the ICP fitness (inlier share) and inlier RMSE (m) of
    its registration (frame 0: 1 and 0), the keyframe it was registered to (-1 for frame 0)."""

    poses_velo: np.ndarray
    fitness: np.ndarray
    rmse: np.ndarray
    target: list


def static_points(seq) -> list[np.ndarray]:
    """Each frame's Velodyne points (N, 3; x forward, y left, z up) with the vehicle-sized clusters
    (``lidar_odometry.vehicle_clusters``) removed: with them, ICP follows the queue beside the ego car."""
    from plot_train.data.loaders.lidar_odometry import vehicle_clusters
    from plot_train.data.loaders.velodyne import read_velodyne_bin

    out = []
    for rec in seq.records:
        pts = read_velodyne_bin(rec.lidar_path)
        keep = np.ones(len(pts), bool)
        for idx in vehicle_clusters(pts):
            keep[idx] = False
        out.append(np.asarray(pts[keep, :3], np.float64))
    return out


def _cloud(points: np.ndarray, cfg: KeyframeIcpConfig):
    import open3d as o3d

    p = points[np.linalg.norm(points[:, :2], axis=1) > cfg.min_range]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p)).voxel_down_sample(cfg.voxel)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=cfg.normal_radius, max_nn=30))
    return pcd


def _icp(source, target, init: np.ndarray, cfg: KeyframeIcpConfig):
    """(source -> target 4x4, fitness, inlier RMSE of the last stage) by point-to-plane ICP from ``init``,
    one stage per ``cfg.max_corr`` entry."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    T = np.asarray(init, np.float64)
    for corr in cfg.max_corr:
        res = reg.registration_icp(source, target, float(corr), T, reg.TransformationEstimationPointToPlane(),
                                   reg.ICPConvergenceCriteria(max_iteration=cfg.iterations))
        T = np.asarray(res.transformation)
    return T, float(res.fitness), float(res.inlier_rmse)


def keyframe_icp(points: list[np.ndarray], cfg: KeyframeIcpConfig = KeyframeIcpConfig()) -> IcpReference:
    """Keyframe ICP over scans (N_t, 3) -> velo_t -> velo_0 poses.

    Keyframe k (frames 0, K, 2K, ...) is registered onto the previous keyframe, starting from the
    previous keyframe step (constant velocity); a frame between keyframes is registered onto the
    keyframe before it, starting from that step's translation scaled to its distance. Not chained
    frame to frame: each small step's error would add up (and short steps bias ICP towards no motion).
    """
    if cfg.keyframe_every < 1:
        raise ValueError(f"keyframe_every must be >= 1, got {cfg.keyframe_every}")
    T = len(points)
    clouds = [_cloud(p, cfg) for p in points]
    poses = np.repeat(np.eye(4)[None], T, axis=0)
    fitness, rmse, target = np.ones(T), np.zeros(T), [-1] * T
    keys = list(range(0, T, cfg.keyframe_every))
    step = np.eye(4)
    for a, b in zip(keys[:-1], keys[1:]):
        step, fitness[b], rmse[b] = _icp(clouds[b], clouds[a], step, cfg)
        poses[b], target[b] = poses[a] @ step, a
    steps = {b: np.linalg.inv(poses[a]) @ poses[b] for a, b in zip(keys[:-1], keys[1:])}
    for t in range(T):
        if t in steps or t == 0:
            continue
        a = (t // cfg.keyframe_every) * cfg.keyframe_every
        full = steps.get(a + cfg.keyframe_every, steps.get(a, np.eye(4)))
        init = np.eye(4)
        init[:3, 3] = full[:3, 3] * (t - a) / cfg.keyframe_every
        rel, fitness[t], rmse[t] = _icp(clouds[t], clouds[a], init, cfg)
        poses[t], target[t] = poses[a] @ rel, a
    return IcpReference(poses, fitness, rmse, target)


@dataclass(frozen=True)
class ParkedCheck:
    """Ego motion between two labeled frames from the ground truth of the vehicles that did not move.

    ``pairs``: (index in frame a's vehicles, index in frame b's) of the parked ones; ``a_from_b``:
    4x4 rigid transform of frame b's camera coordinates into frame a's (Umeyama on their centres);
    ``travel_m``: |translation| (the ego travel from a to b); ``residual_m``: RMS centre residual of
    that fit (the annotation noise); ``centres_a`` / ``centres_b``: (K, 3) geometric centres of the
    parked vehicles, rectified camera 0 frame, metres."""

    frame_a: int
    frame_b: int
    pairs: list
    a_from_b: np.ndarray
    travel_m: float
    residual_m: float
    centres_a: np.ndarray
    centres_b: np.ndarray

    def residual_of(self, a_from_b: np.ndarray, offset: np.ndarray | None = None) -> float:
        """RMS (m) of |a_from_b @ c_b - c_a| over the parked vehicles: how well a trajectory's motion
        b -> a carries them onto where they were. ``offset``: the trajectory's camera is rectified
        camera 0 + offset (the P2 offset for camera-2 poses)."""
        off = np.zeros(3) if offset is None else np.asarray(offset, float)
        M = np.asarray(a_from_b, float)
        res = (self.centres_b + off) @ M[:3, :3].T + M[:3, 3] - (self.centres_a + off)
        return float(np.sqrt(np.mean(np.sum(res**2, axis=1))))


def _same_object(oa, ob, dims_tol: float) -> bool:
    # KITTI annotates one physical object with one size in every frame: type and dims identify it.
    return oa.type == ob.type and bool(np.all(np.abs(oa.dims - ob.dims) <= dims_tol))


def parked_ego_motion(gt_a: GroundTruthFrame, gt_b: GroundTruthFrame, tol_m: float = 0.3,
                      dims_tol: float = 0.05) -> ParkedCheck | None:
    """The largest set of vehicles seen in both frames (same type and size) whose centres move by one
    common translation (within ``tol_m``): the parked ones; the ego motion is the rigid fit of their
    centres (frame b -> frame a). No ground-truth motion flag is used. None with fewer than 3."""
    from plot_train.data.kitti.labels import objects_to_box7
    from plot_train.geometry.boxes import bottom_to_center
    from plot_train.geometry.registration import umeyama

    va, vb = gt_a.vehicles(), gt_b.vehicles()
    ca = bottom_to_center(objects_to_box7(va)[:, :3], objects_to_box7(va)[:, 3:6]) if va else np.zeros((0, 3))
    cb = bottom_to_center(objects_to_box7(vb)[:, :3], objects_to_box7(vb)[:, 3:6]) if vb else np.zeros((0, 3))
    same = [(i, j) for i in range(len(va)) for j in range(len(vb)) if _same_object(va[i], vb[j], dims_tol)]
    best: list = []
    for i, j in same:
        shift = ca[i] - cb[j]
        inl = [(p, q) for p, q in same if np.linalg.norm(ca[p] - cb[q] - shift) <= tol_m]
        if len({p for p, _ in inl}) == len(inl) == len({q for _, q in inl}) and len(inl) > len(best):
            best = inl
    if len(best) < 3:
        return None
    src, dst = cb[[q for _, q in best]], ca[[p for p, _ in best]]
    reg = umeyama(src, dst)
    if not reg.ok:
        return None
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = reg.R, reg.t
    res = dst - (src @ reg.R.T + reg.t)
    return ParkedCheck(gt_a.raw_index, gt_b.raw_index, best, M, float(np.linalg.norm(reg.t)),
                       float(np.sqrt(np.mean(np.sum(res**2, axis=1)))), dst, src)


def relative_motion(poses: np.ndarray, index: dict[int, int], a: int, b: int) -> np.ndarray:
    """cam_b -> cam_a (4x4) of a cam_t -> cam_0 trajectory; ``index`` maps raw frame -> row."""
    return np.linalg.inv(poses[index[a]]) @ poses[index[b]]


def trajectory_scores(est: np.ndarray, ref: np.ndarray) -> dict:
    """Errors of a cam_t -> cam_0 trajectory against a reference (both start at the identity), metres.

    ``ate_m``: RMSE of positions after SE(3) alignment (``lidar_odometry.trajectory_errors``);
    ``ate_unaligned_m``: with none (an aligned ATE can hide a trajectory running backwards); both also
    as % of the reference's path length (sum of its frame-to-frame steps); ``rte_m`` / ``rre_deg``
    per frame; ``travel_*``: distance of the last camera from the first."""
    from plot_train.data.loaders.lidar_odometry import trajectory_errors

    est, ref = np.asarray(est, float), np.asarray(ref, float)
    te = trajectory_errors(est, ref)
    d = est[:, :3, 3] - ref[:, :3, 3]
    ate0 = float(np.sqrt(np.mean(np.sum(d**2, axis=1))))
    path = float(np.sum(np.linalg.norm(np.diff(ref[:, :3, 3], axis=0), axis=1)))
    pct = 100.0 / path if path > 0 else float("nan")
    return {"ate_m": te["ate_m"], "ate_pct": te["ate_m"] * pct, "ate_unaligned_m": ate0,
            "ate_unaligned_pct": ate0 * pct, "rte_m": te["rte_m"], "rre_deg": te["rre_deg"], "path_m": path,
            "travel_est_m": float(np.linalg.norm(est[-1, :3, 3])), "travel_ref_m": float(np.linalg.norm(ref[-1, :3, 3]))}


# ---------------------------------------------------------------------------------- pictures
BEV_COLOURS = {"gt": "#1a9850", "label": "#d73027"}


def _publish(tmp: Path, path: Path) -> Path:
    """Move a finished picture into place (a reader never sees half a file)."""
    os.replace(tmp, path)
    return path


def _tmp_png(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return path.with_name(f".{path.stem}.{os.getpid()}.tmp.png")
IMAGE_COLOURS_BGR = {"gt": (80, 200, 40), "label": (40, 40, 230)}


def _bev_panel(ax, gt_objs: list, label_objs: list, title: str) -> None:
    from plot_train.geometry.boxes import bev_corners

    for objs, key, style in ((gt_objs, "gt", "-"), (label_objs, "label", "--")):
        for o in objs:
            q = bev_corners(o.location, o.dims, np.asarray(o.ry))
            q = np.vstack([q, q[:1]])
            ax.plot(q[:, 0], q[:, 1], style, color=BEV_COLOURS[key], lw=1.4)
            front = q[0:2].mean(0)  # corners 0-1: the +x (heading) face
            ax.plot([o.location[0], front[0]], [o.location[2], front[1]], style, color=BEV_COLOURS[key], lw=1.0)
    ax.plot([0], [0], "k^", ms=6)
    ax.set_xlim(-12, 12)
    ax.set_ylim(-2, 42)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x (m)")


def bev_figure(panels: list[tuple[str, list, list]], path: Path, suptitle: str) -> Path:
    """One row of BEV panels (title, ground-truth objects, label objects): ground truth solid green,
    labels dashed red, a stroke from each centre to its heading face; camera at the origin."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(2.6 * len(panels), 4.6), squeeze=False)
    for ax, (title, gt_objs, lab_objs) in zip(axes[0], panels):
        _bev_panel(ax, gt_objs, lab_objs, title)
    axes[0][0].set_ylabel("z (m)")
    fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
    tmp = _tmp_png(path)
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    return _publish(tmp, path)


def _project_edges(corners: np.ndarray, P: np.ndarray, near: float = 0.1) -> list[tuple[np.ndarray, np.ndarray]]:
    """The 12 box edges (corner order of plot_train.geometry.boxes) clipped to z >= near, projected
    with the 3x4 ``P``: a list of pixel segments."""
    from plot_train.geometry.boxes import BOX_EDGES

    segs = []
    for i, j in BOX_EDGES:
        a, b = corners[i].copy(), corners[j].copy()
        if a[2] < near and b[2] < near:
            continue
        if a[2] < near or b[2] < near:
            s = (near - a[2]) / (b[2] - a[2])
            cut = a + s * (b - a)
            a, b = (cut, b) if a[2] < near else (a, cut)
        uv = (P @ np.vstack([np.c_[a[None], 1.0], np.c_[b[None], 1.0]]).T).T
        segs.append((uv[0, :2] / uv[0, 2], uv[1, :2] / uv[1, 2]))
    return segs


def image_figure(image_path: Path, gt_objs: list, label_objs: list, P: np.ndarray, path: Path,
                 title: str) -> Path:
    """The image with the projected 3D boxes (ground truth green, labels red; both through the full
    3x4 ``P``, as a label_2 reader projects them)."""
    import cv2

    from plot_train.geometry.boxes import box_corners

    img = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
    if img is None:
        raise FileNotFoundError(f"image not readable: {image_path}")
    for objs, key in ((gt_objs, "gt"), (label_objs, "label")):
        for o in objs:
            for p, q in _project_edges(box_corners(o.location, o.dims, np.asarray(o.ry)), P):
                ok, p1, p2 = cv2.clipLine((0, 0, img.shape[1], img.shape[0]), tuple(int(round(v)) for v in p),
                                          tuple(int(round(v)) for v in q))
                if ok:
                    cv2.line(img, p1, p2, IMAGE_COLOURS_BGR[key], 2, cv2.LINE_AA)
    (tw, th), _ = cv2.getTextSize(title, cv2.FONT_HERSHEY_SIMPLEX, 0.7, 2)
    cv2.rectangle(img, (0, 0), (tw + 20, th + 18), (0, 0, 0), -1)
    cv2.putText(img, title, (10, th + 8), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2, cv2.LINE_AA)
    tmp = _tmp_png(path)
    if not cv2.imwrite(str(tmp), img):
        raise OSError(f"could not write {path}")
    return _publish(tmp, path)


def montage(paths: list[Path], out: Path, width: int = 900, colours: int = 64) -> Path:
    """The images stacked vertically, scaled to ``width`` px and palette-quantised (a PNG for the docs:
    four 900 x 272 frames at 64 colours are about 200 KB)."""
    from PIL import Image

    ims = [Image.open(p).convert("RGB") for p in paths]
    ims = [im.resize((width, round(im.height * width / im.width)), Image.LANCZOS) for im in ims]
    canvas = Image.new("RGB", (width, sum(im.height for im in ims)), "white")
    y = 0
    for im in ims:
        canvas.paste(im, (0, y))
        y += im.height
    tmp = _tmp_png(out)
    canvas.quantize(colors=colours, method=Image.Quantize.FASTOCTREE).save(tmp, format="PNG", optimize=True)
    return _publish(tmp, out)


# ---------------------------------------------------------------------------------- one run per box source
@dataclass
class SourceRun:
    """One box source labeled and scored: the label run's folder and wall time, the scores as written
    and with the labels moved into camera 2's own frame (``scores_cam2``), the labels per labeled frame, the
    ``plot-train evaluate`` JSON, the run's poses (cam_t -> cam_0 of camera 2) and, per score, the
    best 2D IoU of a box of the source with that ground truth (``box_iou``: what PLOT was given)."""

    name: str
    boxes_dir: Path
    out: Path
    seconds: float
    scores: list
    scores_cam2: list
    labels: dict
    evaluate: dict
    poses: np.ndarray
    box_iou: list = field(default_factory=list)


def run_source(name: str, seq, data: Path, gt_frames: list[GroundTruthFrame], work: Path,
               offset: np.ndarray, gate_m: float, config: Path | None = None) -> SourceRun:
    """Label the clip with the boxes already written under ``work/boxes_<name>`` and score it."""
    from plot_train.data.kitti.poses import read_poses

    boxes = work / f"boxes_{name}"
    out = work / f"labels_{name}"
    seconds = run_label(data, boxes, out, config)
    scores, scores0, labels, box_iou = [], [], {}, []
    for g in gt_frames:
        objs, side = read_run_labels(out, seq.name, g.raw_index)
        labels[g.raw_index] = objs
        # camera 2's centre in the rectified frame is -t_2 whichever frame the labels are read in
        scores += score_frame(g, objs, side, gate_m=gate_m, camera_centre=-offset)
        scores0 += score_frame(g, objs, side, shift=-offset, gate_m=gate_m, camera_centre=-offset)
        box_iou += source_box_iou(g, boxes / seq.name / f"{g.raw_index:010d}.txt")
    ev = run_evaluate(gt_frames, out / seq.name / "label_2", work / f"evaluate_{name}")
    poses = read_poses(out / "poses" / f"{seq.name}.txt")
    return SourceRun(name, boxes, out, seconds, scores, scores0, labels, ev, poses, box_iou)


def source_box_iou(gt: GroundTruthFrame, box_file: Path) -> list[float]:
    """Per ground-truth vehicle (file order), the best 2D IoU of a box in ``box_file`` (0 without one)."""
    from plot_train.data.kitti.labels import read_label_file
    from plot_train.geometry.iou import iou_2d

    veh = gt.vehicles()
    given = read_label_file(box_file) if box_file.is_file() else []
    if not veh or not given:
        return [0.0] * len(veh)
    iou = iou_2d(np.stack([o.bbox for o in veh]), np.stack([o.bbox for o in given]))
    return [float(v) for v in iou.max(axis=1)]


def camera_motion(seq, gt_frames: list[GroundTruthFrame], runs: list[SourceRun], chained: np.ndarray | None,
                  configs: list[KeyframeIcpConfig], work: Path) -> dict:
    """The keyframe ICP reference (``configs[0]``; written to ``work/reference_poses.txt``; the other
    configs as comparison rows), its check against the parked vehicles between the first and last
    labeled frames, and every trajectory's scores against it."""
    from plot_train.data.kitti.poses import write_poses
    from plot_train.data.loaders.lidar_odometry import velo_poses_to_camera

    t0 = time.perf_counter()
    points = static_points(seq)
    icps = [keyframe_icp(points, c) for c in configs]
    seconds = time.perf_counter() - t0
    ref = velo_poses_to_camera(icps[0].poses_velo, seq.velo_to_cam)
    write_poses(work / "reference_poses.txt", ref)
    index = {int(r.key[1]): k for k, r in enumerate(seq.records)}
    trajs = {f"LiDAR ICP, keyframes every {configs[0].keyframe_every} (reference)": ref}
    for c, icp in zip(configs[1:], icps[1:]):
        trajs[f"LiDAR ICP, keyframes every {c.keyframe_every}"] = velo_poses_to_camera(icp.poses_velo, seq.velo_to_cam)
    if chained is not None:
        trajs["LiDAR ICP, chained frame to frame (`lidar_reference_trajectory`)"] = chained
    trajs.update({f"PLOT, `{r.name}` boxes": r.poses for r in runs})
    parked = parked_ego_motion(gt_frames[0], gt_frames[-1]) if len(gt_frames) >= 2 else None
    offset = np.asarray(seq.meta["calib"].rect_to_cam_offset, float)
    rows = {}
    for name, P in trajs.items():
        row = dict(trajectory_scores(P, ref))
        if parked is not None:
            M = relative_motion(P, index, parked.frame_a, parked.frame_b)
            row["travel_ab_m"] = float(np.linalg.norm(M[:3, 3]))
            row["parked_residual_m"] = parked.residual_of(M, offset)
        rows[name] = row
    fit = icps[0].fitness[1:]
    return {"rows": rows, "parked": parked, "seconds_reference": seconds,
            "fitness_median": float(np.median(fit)) if fit.size else float("nan"),
            "rmse_median_m": float(np.median(icps[0].rmse[1:])) if fit.size else float("nan"),
            "keyframe_every": configs[0].keyframe_every}


def draw_pictures(seq, gt_frames: list[GroundTruthFrame], runs: list[SourceRun], work: Path,
                  docs_images: Path | None) -> list[Path]:
    """BEV and image pictures per source under ``work/pictures``; with ``docs_images``, small copies
    (``real_labels_bev_<source>.png``, ``real_labels_frames_<source>.png``) there. Returns the docs copies."""
    P = np.asarray(seq.meta["calib"].P, float)
    images = {int(r.key[1]): Path(r.image_path) for r in seq.records}
    pics = work / "pictures"
    copies = []
    for run in runs:
        panels = [(f"frame {g.raw_index} (object {g.object_id})", g.vehicles(),
                   [o for o in run.labels[g.raw_index] if o.type in VEHICLES]) for g in gt_frames]
        bev = bev_figure(panels, pics / f"bev_{run.name}.png",
                         f"`{run.name}` boxes: ground truth (green) vs PLOT labels as written (red, dashed)")
        frames = [image_figure(images[g.raw_index], g.vehicles(), panels[k][2], P,
                               pics / f"frame_{g.raw_index:06d}_{run.name}.png",
                               f"frame {g.raw_index}, {run.name} boxes: GT green, labels red")
                  for k, g in enumerate(gt_frames)]
        if docs_images is not None:
            docs_images.mkdir(parents=True, exist_ok=True)
            dst = docs_images / f"real_labels_bev_{run.name}.png"
            tmp = _tmp_png(dst)
            shutil.copyfile(bev, tmp)
            copies.append(_publish(tmp, dst))
            copies.append(montage(frames, docs_images / f"real_labels_frames_{run.name}.png"))
    return copies


# ---------------------------------------------------------------------------------- tables
def _f(v, fmt: str = ".2f") -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, fmt)


def objects_table(run: SourceRun) -> str:
    """Per ground-truth vehicle: the matched label's errors (as written)."""
    head = ("| frame | GT | dist (m) | moderate | given 2D box IoU | BEV IoU | 3D IoU | centre err (m) | "
            "heading err (deg) | size err | motion | flags |\n|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    box_iou = run.box_iou or [float("nan")] * len(run.scores)
    for s, biou in zip(run.scores, box_iou):
        start = f"| {s.frame} | {s.gt_type} | {s.distance_m:.1f} | {'yes' if s.moderate else 'no'} | {_f(biou)} | "
        if s.label_index is None:
            rows.append(start + "missed | | | | | | |")
            continue
        head_txt = f"{s.heading_error_deg:.1f}" + (" (flipped)" if s.flipped else "")
        flags = ", ".join(f for f in s.flags if not f.startswith("mask:"))
        rows.append(start + f"{s.bev_iou:.2f} | {s.iou_3d:.2f} | {s.centre_error_m:.2f} | {head_txt} | "
                    f"{100 * s.size_error:.0f} % | {s.motion} | {flags} |")
    return head + "\n" + "\n".join(rows)


def summary_table(runs: list[SourceRun]) -> str:
    """Per source x (moderate, all) x (as written, moved to camera 2): how many were given a 2D box
    (IoU >= 0.5), recall and medians."""
    head = ("| boxes | objects | labels | n | given a box | matched | recall 3D IoU 0.5 | recall 0.3 | "
            "median BEV IoU | median 3D IoU | median centre err (m) | median heading err (deg) | flipped | "
            "median size err | size-prior boxes |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for run in runs:
        box_iou = run.box_iou or [float("nan")] * len(run.scores)
        for frame_name, scores in (("as written", run.scores), ("moved to camera 2 (+t_2)", run.scores_cam2)):
            for subset in ("moderate", "all"):
                keep = [k for k, s in enumerate(scores) if s.moderate or subset == "all"]
                m = summarise([scores[k] for k in keep])
                given = sum(box_iou[k] >= 0.5 for k in keep)
                rows.append(f"| `{run.name}` | {subset} | {frame_name} | {m.n} | {given} | {m.matched} | "
                            f"{_f(100 * m.recall['0.5'], '.0f')} % | {_f(100 * m.recall['0.3'], '.0f')} % | "
                            f"{_f(m.median_bev_iou)} | {_f(m.median_iou_3d)} | {_f(m.median_centre_error_m)} | "
                            f"{_f(m.median_heading_error_deg, '.1f')} | {m.flipped} | "
                            f"{_f(100 * m.median_size_error, '.0f')} % | {m.size_prior_boxes} |")
    return head + "\n" + "\n".join(rows)


def oracle_recall_table(runs: list[SourceRun]) -> str:
    """Per source, moderate ground truth, labels as written: recall at each 3D IoU with one attribute
    of every matched label taken from the ground truth (``none``: as written)."""
    from plot_train.eval.error_analysis import SUBSTITUTIONS

    head = ("| boxes | 3D IoU | " + " | ".join(SUBSTITUTIONS) + " |\n|---|---|" + "---|" * len(SUBSTITUTIONS))
    rows = []
    for run in runs:
        m = summarise([s for s in run.scores if s.moderate])
        for t in RECALL_IOUS:
            cells = [_f(100 * m.oracle_recall[sub][f"{t:g}"], ".0f") + " %" if m.oracle_recall else "-"
                     for sub in SUBSTITUTIONS]
            rows.append(f"| `{run.name}` | {t:g} | " + " | ".join(cells) + " |")
    return head + "\n" + "\n".join(rows)


def evaluate_table(runs: list[SourceRun]) -> str:
    """``plot-train evaluate`` Car AP (R40, %) Easy / Moderate / Hard."""
    head = ("| boxes | AP_3D@0.5 | AP_3D@0.3 | AP_BEV@0.5 | AP_BEV@0.3 |\n|---|---|---|---|---|")
    rows = []
    for run in runs:
        car = run.evaluate.get("Car", {})
        cells = [" / ".join(_f(v, ".1f") for v in car.get(m, {}).get("R40", {}).get(t, []))
                 for m, t in (("3d", "0.5"), ("3d", "0.3"), ("bev", "0.5"), ("bev", "0.3"))]
        rows.append(f"| `{run.name}` | " + " | ".join(cells) + " |")
    return head + "\n" + "\n".join(rows)


def motion_table(motion: dict) -> str:
    """Each trajectory against the keyframe ICP reference, and its ego travel between the parked check's frames."""
    parked = motion["parked"]
    ab = f"{parked.frame_a}->{parked.frame_b}" if parked else "a->b"
    head = (f"| trajectory | ATE (m) | ATE % of path | ATE unaligned (m) | unaligned % | RTE (m/frame) | "
            f"RRE (deg/frame) | travel est / ref (m) | travel {ab} (m) | parked vehicles' residual (m) |\n"
            "|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    if parked is not None:
        rows.append(f"| parked vehicles' ground truth ({len(parked.pairs)} vehicles, RMS residual "
                    f"{parked.residual_m:.3f} m) | | | | | | | | {parked.travel_m:.2f} | {parked.residual_m:.3f} |")
    for name, r in motion["rows"].items():
        rows.append(f"| {name} | {_f(r.get('ate_m'), '.3f')} | {_f(r.get('ate_pct'), '.1f')} | "
                    f"{_f(r.get('ate_unaligned_m'), '.3f')} | {_f(r.get('ate_unaligned_pct'), '.1f')} | "
                    f"{_f(r.get('rte_m'), '.3f')} | {_f(r.get('rre_deg'), '.3f')} | "
                    f"{_f(r.get('travel_est_m'))} / {_f(r.get('travel_ref_m'))} | {_f(r.get('travel_ab_m'))} | "
                    f"{_f(r.get('parked_residual_m'), '.3f')} |")
    return head + "\n" + "\n".join(rows)


def results_json(seq, gt_frames, offset, runs: list[SourceRun], motion: dict, args) -> dict:
    """Everything the tables show, as plain JSON (numpy arrays left to atomic_write_json)."""
    def summ(scores):
        return {k: asdict(summarise([s for s in scores if s.moderate or k == "all"])) for k in ("moderate", "all")}

    parked = motion["parked"]
    return {
        "clip": str(args.clip), "drive": args.drive, "frames": len(seq),
        "label_config": None if args.label_config is None else str(args.label_config), "labeled_frames":
            {g.raw_index: g.object_id for g in gt_frames}, "p2_offset_m": offset.tolist(),
        "sources": {r.name: {"label_seconds": r.seconds, "as_written": summ(r.scores),
                             "camera2": summ(r.scores_cam2), "objects": [asdict(s) for s in r.scores],
                             "given_box_iou": r.box_iou,
                             "evaluate": r.evaluate} for r in runs},
        "camera_motion": {**{k: v for k, v in motion.items() if k != "parked"},
                          "parked": None if parked is None else asdict(parked)},
    }


# ---------------------------------------------------------------------------------- main
def _default_shared() -> Path:
    env = os.environ.get("PLOT_TRAIN_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"


def parse_args(argv=None) -> argparse.Namespace:
    shared = _default_shared()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, required=True, help="work folder (box files, label runs, pictures, results)")
    ap.add_argument("--clip", type=Path, default=shared / "kitti_raw_clip", help="KITTI raw DATE folder or drive")
    ap.add_argument("--labels-tar", type=Path, default=shared / "kitti_object_labels" / "label_2.tar.gz")
    ap.add_argument("--mapping", type=Path, default=shared / "kitti_object_labels" / "mapping",
                    help="devkit mapping folder (train_mapping.txt, train_rand.txt)")
    ap.add_argument("--drive", default=DRIVE, help="the clip's raw drive name in the devkit mapping")
    ap.add_argument("--frames", type=int, default=None, help="use the clip's first N frames (default all)")
    ap.add_argument("--sources", nargs="+", choices=SOURCES, default=list(SOURCES))
    ap.add_argument("--empty-box-files", action="store_true",
                    help="gt source: an empty box file for every unlabeled frame (default: no file)")
    ap.add_argument("--keyframe-every", type=int, nargs="+", default=[KeyframeIcpConfig.keyframe_every],
                    help="frames between ICP keyframes; the first is the reference, others are compared")
    ap.add_argument("--match-gate", type=float, default=2.0, help="m: a no-overlap match's BEV centre distance")
    ap.add_argument("--docs-images", type=Path, default=None, help="also write small PNGs for the docs here")
    ap.add_argument("--boxes-from", type=Path, default=None,
                    help="reuse the box folders (boxes_<source>) of an earlier --work folder instead of deriving "
                         "them again: Open3D's threaded RANSAC / DBSCAN make the LiDAR-cluster boxes vary a little "
                         "from run to run, so compare labeler changes on the same boxes")
    ap.add_argument("--label-config", type=Path, default=None,
                    help="YAML handed to `plot-train label --config` (PlotConfig keys: switch mechanisms)")
    return ap.parse_args(argv)


def prepare_boxes(args, seq, gt_frames: list[GroundTruthFrame], work: Path) -> np.ndarray | None:
    """Write (or copy from ``--boxes-from``) the box folders of the chosen sources under ``work``.
    Returns the chained frame-to-frame LiDAR ICP poses when the lidar boxes were derived here."""
    for name in args.sources:
        shutil.rmtree(work / f"boxes_{name}", ignore_errors=True)
    if args.boxes_from is not None:
        for name in args.sources:
            src = Path(args.boxes_from) / f"boxes_{name}"
            if not src.is_dir():
                raise SystemExit(f"--boxes-from {args.boxes_from}: no folder {src.name} (run without it once)")
            shutil.copytree(src, work / f"boxes_{name}")
        return None
    chained = None
    if "lidar" in args.sources:
        chained = write_cluster_boxes(seq, work / "boxes_lidar")["poses"]
    if "gt" in args.sources:
        write_gt_boxes(seq, gt_frames, work / "boxes_gt", args.empty_box_files)
    return chained


def main(argv=None) -> int:
    args = parse_args(argv)
    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    seq = load_clip(args.clip, args.frames)
    data = clip_view(seq, work / "clip") if args.frames is not None else Path(args.clip)
    raws = [int(r.key[1]) for r in seq.records]
    paths = BenchPaths(Path(args.clip), args.labels_tar, args.mapping, args.drive, work)
    gt_frames = load_ground_truth(paths, raws)
    if not gt_frames:
        raise SystemExit(f"none of the clip's frames {raws[0]}-{raws[-1]} is a KITTI object frame of {args.drive}")
    offset = p2_offset_m(Path(seq.meta["drive_dir"]).parent)
    chained = prepare_boxes(args, seq, gt_frames, work)
    config = args.label_config.resolve() if args.label_config is not None else None
    runs = [run_source(s, seq, data, gt_frames, work, offset, args.match_gate, config) for s in args.sources]
    configs = [KeyframeIcpConfig(keyframe_every=k) for k in args.keyframe_every]
    motion = camera_motion(seq, gt_frames, runs, chained, configs, work)
    copies = draw_pictures(seq, gt_frames, runs, work, args.docs_images)
    from plot_train.data.atomic import atomic_write_json

    atomic_write_json(work / "results.json", results_json(seq, gt_frames, offset, runs, motion, args))
    print(f"\n## Real KITTI clip: {seq.name} ({args.drive}), {len(seq)} frames; labeled frames "
          + ", ".join(f"{g.raw_index} = {g.object_id}" for g in gt_frames)
          + f"; P2 offset t_2 = ({offset[0]:.4f}, {offset[1]:.4f}, {offset[2]:.4f}) m\n")
    for run in runs:
        print(f"### `{run.name}` boxes, per object (labels as written; `plot-train label` {run.seconds:.0f} s)\n")
        print(objects_table(run) + "\n")
    print("### Summary (recall: share of ground truth reaching the 3D IoU; medians over matched)\n")
    print(summary_table(runs) + "\n")
    print("### What limits the labels: moderate recall with one attribute of each matched label from the ground "
          "truth (labels as written; plot_train/eval/error_analysis.py)\n")
    print(oracle_recall_table(runs) + "\n")
    print("### `plot-train evaluate --classes Car` (R40, %, Easy / Moderate / Hard; Van ignored, Truck not Car)\n")
    print(evaluate_table(runs) + "\n")
    print(f"### Camera motion vs LiDAR ICP (keyframes every {motion['keyframe_every']}, vehicles removed; "
          f"median fitness {motion['fitness_median']:.2f}, inlier RMSE {motion['rmse_median_m']:.3f} m)\n")
    print(motion_table(motion) + "\n")
    for p in copies:
        kb = p.stat().st_size / 1024
        print(f"docs picture {p} ({kb:.0f} KB{', over 300 KB' if kb > 300 else ''})")
    print(f"results: {work / 'results.json'}; pictures: {work / 'pictures'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
