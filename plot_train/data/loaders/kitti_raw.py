"""KITTI raw drives: ``DATE/DATE_drive_XXXX_sync/image_02/data/*.png`` with the day's calibration.

Layout (KITTI raw devkit ``readme.txt``)::

    DATE/calib_cam_to_cam.txt, calib_velo_to_cam.txt, calib_imu_to_velo.txt
    DATE/<drive>/image_0c/data/NNNNNNNNNN.png     (+ image_0c/timestamps.txt)
    DATE/<drive>/velodyne_points/data/NNNNNNNNNN.bin   float32 x y z reflectance
    DATE/<drive>/oxts/data/NNNNNNNNNN.txt              30 OXTS values

Any folder holding ``image_0c/data`` is accepted as a drive (the real sample's drive folder is
``clip_sync``). The per-sequence layout the synthetic world writes (``SEQ/image_02/NNNNNN.png``,
``SEQ/calib.txt`` in the object / tracking calibration format, ``SEQ/poses.txt`` KITTI odometry
rows cam_t -> cam_0) is read too: flat ``image_0c/`` when there is no ``data/``, ``calib.txt``
when the day's calibration files are absent, ``poses.txt`` when there is no OXTS. Timestamps: seconds since the drive's first image from ``timestamps.txt``; without
it, index / 10 (KITTI's 10 Hz). Poses (cam_t -> cam_0 of the chosen camera) come from OXTS when
``oxts/data`` and ``calib_imu_to_velo.txt`` are there, else ``FrameSequence.poses`` is None.
"""

from __future__ import annotations

import datetime as _dt
import os
from pathlib import Path

import numpy as np

from plot_train.data.loaders._io import (
    IMAGE_SUFFIXES,
    FileFormatError,
    numbered_files,
    require_dir,
)
from plot_train.data.loaders.calib import read_object_calib, read_raw_calib
from plot_train.data.loaders.oxts import imu_poses_to_camera, oxts_to_imu_poses, read_oxts_folder
from plot_train.data.loaders.source import FrameRecord, FrameSequence

KITTI_FPS = 10.0


def find_raw_drives(root: str | os.PathLike, camera: int = 2) -> list[Path]:
    """Drive folders under ``root`` (or ``root`` itself) that hold ``image_0c/data``; sorted."""
    root = require_dir(root, "KITTI raw folder")
    sub = f"image_0{camera}"
    if _is_drive(root, camera):
        return [root]
    found = sorted(p.parent for p in root.glob(f"**/{sub}") if _is_drive(p.parent, camera))
    if not found:
        raise FileNotFoundError(f"no KITTI raw drive (a folder with {sub}/data/) under {root}")
    return found


def _is_drive(folder: Path, camera: int) -> bool:
    img = folder / f"image_0{camera}"
    if (img / "data").is_dir():
        return True
    return img.is_dir() and (folder / "calib.txt").is_file()


def _image_dir(drive: Path, camera: int) -> Path:
    img = drive / f"image_0{camera}"
    return img / "data" if (img / "data").is_dir() or not img.is_dir() else img


def read_timestamps(path: Path) -> np.ndarray:
    """KITTI ``timestamps.txt`` ('2011-09-26 13:02:25.964389445' per line) as seconds since line 1."""
    secs = []
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        line = line.strip()
        if not line:
            continue
        try:
            day, clock = line.split()
            hh, mm, ss = clock.split(":")
            base = _dt.datetime.strptime(day, "%Y-%m-%d").replace(tzinfo=_dt.timezone.utc).timestamp()
            secs.append(base + int(hh) * 3600 + int(mm) * 60 + float(ss))
        except ValueError:
            raise FileFormatError(path, f"line {n}", f"not a 'YYYY-MM-DD HH:MM:SS.fff' timestamp: {line!r}") from None
    arr = np.asarray(secs, dtype=np.float64)
    return arr - arr[0] if len(arr) else arr


def load_kitti_raw_drive(drive_dir: str | os.PathLike, *, calib_dir: str | os.PathLike | None = None,
                         camera: int = 2, name: str | None = None) -> FrameSequence:
    """Index one KITTI raw drive as a FrameSequence (no image is decoded here).

    ``calib_dir`` defaults to the drive's parent (the DATE folder). ``name`` (the sequence name
    in frame keys) defaults to the drive folder's name. ``velo_to_cam`` is Velodyne -> camera c.
    """
    drive = require_dir(drive_dir, "KITTI raw drive")
    day = Path(calib_dir) if calib_dir is not None else drive.parent
    if not (day / "calib_cam_to_cam.txt").is_file() and (drive / "calib.txt").is_file():
        calib = read_object_calib(drive / "calib.txt", camera=camera)
    else:
        calib = read_raw_calib(day, camera=camera)
    name = name or drive.name
    images = numbered_files(_image_dir(drive, camera), IMAGE_SUFFIXES, "KITTI raw images")
    ids = [i for i, _ in images]
    ts_path = drive / f"image_0{camera}" / "timestamps.txt"
    stamps = None
    if ts_path.is_file():
        # timestamps.txt has one line per image of the full drive, in file-index order.
        all_stamps = read_timestamps(ts_path)
        if len(all_stamps) > max(ids):
            stamps = all_stamps[ids]
    if stamps is None:
        stamps = np.asarray(ids, dtype=np.float64) / KITTI_FPS
    velo_dir = drive / "velodyne_points" / "data"
    records = []
    for (idx, img), ts in zip(images, stamps):
        scan = velo_dir / f"{idx:010d}.bin"
        records.append(FrameRecord(key=(name, idx), image_path=img, K=calib.K, timestamp=float(ts),
                                   p2_offset=calib.p2_offset, lidar_path=scan if scan.is_file() else None))
    poses = None
    oxts_dir = drive / "oxts" / "data"
    if oxts_dir.is_dir() and calib.imu_to_cam() is not None:
        poses = imu_poses_to_camera(oxts_to_imu_poses(read_oxts_folder(oxts_dir, ids)), calib.imu_to_cam())
    elif (drive / "poses.txt").is_file():
        from plot_train.data.kitti.poses import read_poses

        all_poses = read_poses(drive / "poses.txt")
        if max(ids) >= len(all_poses):
            raise FileFormatError(drive / "poses.txt", None, f"{len(all_poses)} poses, but image {max(ids)} exists")
        first_inv = np.linalg.inv(all_poses[ids[0]])
        poses = np.einsum("ij,tjk->tik", first_inv, all_poses[ids])
    return FrameSequence(name=name, records=records, poses=poses, velo_to_cam=calib.velo_to_cam(),
                         meta={"layout": "kitti-raw", "drive_dir": drive, "calib": calib, "camera": camera})


def load_kitti_raw(root: str | os.PathLike, *, camera: int = 2) -> list[FrameSequence]:
    """Every drive under ``root`` (a DATE folder, a tree of them, or one drive folder)."""
    return [load_kitti_raw_drive(d, camera=camera) for d in find_raw_drives(root, camera)]
