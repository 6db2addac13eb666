"""KITTI tracking: ``image_02/NNNN/*.png``, ``label_02/NNNN.txt``, ``oxts/NNNN.txt``, ``calib/NNNN.txt``.

Layout (KITTI tracking devkit ``readme.txt``), under ``ROOT/training`` or ``ROOT/testing``::

    image_02/NNNN/FFFFFF.png   calib/NNNN.txt (P0..P3, R_rect, Tr_velo_cam, Tr_imu_velo)
    label_02/NNNN.txt          frame track_id type truncated occluded alpha bbox(4) h w l x y z ry [score]
    oxts/NNNN.txt              one 30-value OXTS record per frame, line i = frame i
    velodyne/NNNN/FFFFFF.bin   (optional)

Track ids are kept (``read_sequence_labels``) for the tracking-consistency metrics. Poses are
cam_t -> cam_0 of camera 2 from OXTS (devkit convention, :mod:`plot_train.data.loaders.oxts`).
``root`` may be the folder holding ``training/`` or the split folder itself.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from plot_train.data.kitti.objects import KittiObject
from plot_train.data.loaders._io import (
    IMAGE_SUFFIXES,
    FileFormatError,
    numbered_files,
    require_dir,
    require_file,
)
from plot_train.data.loaders.calib import CameraCalib, read_object_calib
from plot_train.data.loaders.kitti_raw import KITTI_FPS
from plot_train.data.loaders.oxts import imu_poses_to_camera, oxts_to_imu_poses, read_oxts_lines
from plot_train.data.loaders.source import FrameRecord, FrameSequence


def split_dir(root: str | os.PathLike, split: str = "training") -> Path:
    """``root/split`` when it exists, else ``root`` itself when it holds calib/ or label_02/."""
    root = Path(root)
    if (root / split).is_dir():
        return root / split
    if (root / "calib").is_dir() or (root / "label_02").is_dir() or (root / "image_02").is_dir():
        return root
    raise FileNotFoundError(f"KITTI tracking split folder not found: {root / split}")


def _seq_name(sequence: str | int) -> str:
    return f"{int(sequence):04d}"


def list_tracking_sequences(root: str | os.PathLike, split: str = "training") -> list[str]:
    """The sequence names (``'0000'``...) that have a calibration file, sorted."""
    base = split_dir(root, split)
    calib = require_dir(base / "calib", "KITTI tracking calib folder")
    return sorted(p.stem for p in calib.glob("*.txt") if p.stem.isdigit())


def tracking_calib(root: str | os.PathLike, sequence: str | int, split: str = "training",
                   camera: int = 2) -> CameraCalib:
    """The calibration of one tracking sequence (``calib/NNNN.txt``)."""
    return read_object_calib(split_dir(root, split) / "calib" / f"{_seq_name(sequence)}.txt", camera=camera)


def tracking_poses(root: str | os.PathLike, sequence: str | int, split: str = "training",
                   camera: int = 2) -> np.ndarray:
    """(T, 4, 4) poses cam_t -> cam_0 of camera ``camera`` from ``oxts/NNNN.txt`` (line t = frame t)."""
    base = split_dir(root, split)
    name = _seq_name(sequence)
    calib = tracking_calib(root, name, split, camera)
    if calib.imu_to_cam() is None:
        raise FileFormatError(base / "calib" / f"{name}.txt", "Tr_imu_velo", "missing (needed for poses)")
    return imu_poses_to_camera(oxts_to_imu_poses(read_oxts_lines(base / "oxts" / f"{name}.txt")), calib.imu_to_cam())


def _parse_tracking_labels(path: Path) -> dict[int, list[tuple[int, KittiObject]]]:
    """Private fallback reader of a label_02 file (used when plot_train.data.kitti.tracking is absent)."""
    out: dict[int, list[tuple[int, KittiObject]]] = {}
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) not in (17, 18):
            raise FileFormatError(path, f"line {n}", f"expected 17 or 18 columns, found {len(parts)}")
        try:
            v = [float(x) for x in parts[3:]]
            frame, tid = int(parts[0]), int(parts[1])
        except ValueError as exc:
            raise FileFormatError(path, f"line {n}", f"not a number ({exc})") from None
        obj = KittiObject(type=parts[2], truncated=v[0], occluded=int(v[1]), alpha=v[2], bbox=v[3:7],
                          dims=v[7:10], location=v[10:13], ry=v[13], score=v[14] if len(v) > 14 else None)
        out.setdefault(frame, []).append((tid, obj))
    return out


def read_sequence_labels(root: str | os.PathLike, sequence: str | int,
                         split: str = "training") -> dict[int, list[tuple[int, KittiObject]]]:
    """{frame: [(track_id, KittiObject), ...]} of ``label_02/NNNN.txt`` (DontCare has id -1).

    Uses the geometry helper's ``plot_train.data.kitti.tracking.read_tracking_labels`` when it is
    installed, else an equivalent private reader.
    """
    path = require_file(split_dir(root, split) / "label_02" / f"{_seq_name(sequence)}.txt",
                        "KITTI tracking label file")
    try:
        from plot_train.data.kitti.tracking import read_tracking_labels
    except ImportError:
        return _parse_tracking_labels(path)
    return read_tracking_labels(path)


def load_kitti_tracking_sequence(root: str | os.PathLike, sequence: str | int, *, split: str = "training",
                                 camera: int = 2) -> FrameSequence:
    """Index one tracking sequence (images, calibration, OXTS poses when present, scans when present).

    Frame keys are (``'NNNN'``, frame index); timestamps are index / 10 s (KITTI tracking ships no
    timestamps). ``meta['labels_path']`` is the label_02 file (read it with read_sequence_labels).
    """
    base = split_dir(root, split)
    name = _seq_name(sequence)
    calib = tracking_calib(root, name, split, camera)
    images = numbered_files(base / f"image_0{camera}" / name, IMAGE_SUFFIXES, "KITTI tracking images")
    velo_dir = base / "velodyne" / name
    records = []
    for idx, img in images:
        scan = velo_dir / f"{idx:06d}.bin"
        records.append(FrameRecord(key=(name, idx), image_path=img, K=calib.K, timestamp=idx / KITTI_FPS,
                                   p2_offset=calib.p2_offset, lidar_path=scan if scan.is_file() else None))
    poses = None
    if (base / "oxts" / f"{name}.txt").is_file() and calib.imu_to_cam() is not None:
        all_poses = tracking_poses(root, name, split, camera)
        ids = [i for i, _ in images]
        if max(ids) >= len(all_poses):
            raise FileFormatError(base / "oxts" / f"{name}.txt", None,
                                  f"{len(all_poses)} records, but image {max(ids):06d} exists")
        poses = all_poses[ids]
    return FrameSequence(name=name, records=records, poses=poses, velo_to_cam=calib.velo_to_cam(),
                         meta={"layout": "kitti-tracking", "calib": calib, "camera": camera,
                               "labels_path": base / "label_02" / f"{name}.txt"})
