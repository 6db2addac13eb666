"""KITTI-360 perspective camera 00, with the training / test protocol of VSRD and MonoSOWA.

Layout (KITTI-360 documentation, "Data format")::

    ROOT/calibration/perspective.txt       P_rect_00: 3x4, R_rect_00: 3x3, S_rect_00: W H
    ROOT/calibration/calib_cam_to_velo.txt  3x4, unrectified camera 00 -> Velodyne (optional)
    ROOT/data_2d_raw/SEQ/image_00/data_rect/NNNNNNNNNN.png
    ROOT/data_poses/SEQ/cam0_to_world.txt   'frame r00 ... r33' (16 values): rectified cam 00 -> world (optional)
    ROOT/data_3d_raw/SEQ/velodyne_points/data/NNNNNNNNNN.bin                             (optional)

with SEQ = ``2013_05_28_drive_XXXX_sync``. Split (VSRD / MonoSOWA protocol): training sequences
0000 0002 0004 0005 0006 0009, test sequence 0010.

Poses: ``cam0_to_world.txt`` covers only the frames where the vehicle moved, so the sequence's
``poses`` (cam_t -> cam_0 of its first frame) are set only when every loaded frame has one;
otherwise ``meta['cam0_to_world']`` holds {frame: (4, 4)} for the frames that do.
The 3D boxes (``ROOT/data_3d_bboxes/train/SEQ.xml``, path in ``meta['boxes_path']`` when present)
convert to KITTI labels with :func:`plot_train.data.loaders.kitti360_boxes.sequence_labels`.
"""

from __future__ import annotations

import os

import numpy as np

from plot_train.data.loaders._io import (
    IMAGE_SUFFIXES,
    FileFormatError,
    get_matrix,
    numbered_files,
    read_key_values,
    require_dir,
    require_file,
    to4x4,
)
from plot_train.data.loaders.kitti_raw import KITTI_FPS
from plot_train.data.loaders.source import FrameRecord, FrameSequence

KITTI360_TRAIN_SEQUENCES = ("0000", "0002", "0004", "0005", "0006", "0009")
KITTI360_TEST_SEQUENCES = ("0010",)


def kitti360_sequence_name(sequence: str | int) -> str:
    """``2013_05_28_drive_XXXX_sync`` for a drive number (or the name itself)."""
    s = str(sequence)
    if s.startswith("2013_"):
        return s
    return f"2013_05_28_drive_{int(s):04d}_sync"


def kitti360_split(split: str) -> tuple[str, ...]:
    """The sequence names of the VSRD / MonoSOWA ``train`` or ``test`` split."""
    if split == "train":
        return tuple(kitti360_sequence_name(s) for s in KITTI360_TRAIN_SEQUENCES)
    if split == "test":
        return tuple(kitti360_sequence_name(s) for s in KITTI360_TEST_SEQUENCES)
    raise ValueError(f"KITTI-360 split must be 'train' or 'test', got {split!r}")


def read_perspective_calib(path: str | os.PathLike, camera: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(P_rect_0c (3, 4), R_rect_0c (3, 3)) from ``calibration/perspective.txt``."""
    path = require_file(path, "KITTI-360 perspective.txt")
    kv = read_key_values(path)
    return get_matrix(kv, path, f"P_rect_0{camera}", (3, 4)), get_matrix(kv, path, f"R_rect_0{camera}", (3, 3))


def read_cam0_to_world(path: str | os.PathLike) -> dict[int, np.ndarray]:
    """{frame: (4, 4) rectified camera 00 -> world} from ``cam0_to_world.txt`` (17 values a line)."""
    path = require_file(path, "KITTI-360 cam0_to_world.txt")
    out = {}
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 17:
            raise FileFormatError(path, f"line {n}", f"expected frame + 16 values, found {len(parts)} values")
        try:
            out[int(parts[0])] = np.array([float(x) for x in parts[1:]]).reshape(4, 4)
        except ValueError as exc:
            raise FileFormatError(path, f"line {n}", f"not a number ({exc})") from None
    return out


def load_kitti360_sequence(root: str | os.PathLike, sequence: str | int, *, camera: int = 0) -> FrameSequence:
    """Index one KITTI-360 sequence of perspective camera ``camera`` (00 by the protocol).

    Frame keys are (SEQ, frame index); timestamps index / 10 s. ``velo_to_cam`` (Velodyne ->
    rectified camera 00) is set when ``calib_cam_to_velo.txt`` exists.
    """
    root = require_dir(root, "KITTI-360 root")
    name = kitti360_sequence_name(sequence)
    P, R_rect = read_perspective_calib(root / "calibration" / "perspective.txt", camera)
    K = P[:, :3].copy()
    images = numbered_files(root / "data_2d_raw" / name / f"image_0{camera}" / "data_rect", IMAGE_SUFFIXES,
                            "KITTI-360 rectified images")
    velo_dir = root / "data_3d_raw" / name / "velodyne_points" / "data"
    records = []
    for idx, img in images:
        scan = velo_dir / f"{idx:010d}.bin"
        records.append(FrameRecord(key=(name, idx), image_path=img, K=K, timestamp=idx / KITTI_FPS,
                                   p2_offset=P[:, 3].copy(), lidar_path=scan if scan.is_file() else None))
    velo_to_cam = None
    c2v_path = root / "calibration" / "calib_cam_to_velo.txt"
    if c2v_path.is_file():
        vals = c2v_path.read_text().split()
        try:
            cam_to_velo = to4x4(np.array([float(x) for x in vals]).reshape(3, 4))
        except ValueError:
            raise FileFormatError(c2v_path, None, f"expected 12 numbers, found {len(vals)} values") from None
        # Velodyne -> unrectified cam 00 -> rectified cam 00 (R_rect), then the P column offset.
        offset = np.eye(4)
        offset[:3, 3] = np.linalg.solve(K, P[:, 3])
        velo_to_cam = offset @ to4x4(R_rect) @ np.linalg.inv(cam_to_velo)
    meta = {"layout": "kitti360", "camera": camera, "P_rect": P, "R_rect": R_rect, "root": root}
    for sub in ("train", "train_full", "test"):
        boxes_path = root / "data_3d_bboxes" / sub / f"{name}.xml"
        if boxes_path.is_file():
            meta["boxes_path"] = boxes_path
            break
    poses = None
    pose_path = root / "data_poses" / name / "cam0_to_world.txt"
    if pose_path.is_file():
        c2w = read_cam0_to_world(pose_path)
        meta["cam0_to_world"] = c2w
        ids = [i for i, _ in images]
        if all(i in c2w for i in ids):
            first_inv = np.linalg.inv(c2w[ids[0]])
            poses = np.stack([first_inv @ c2w[i] for i in ids])
    return FrameSequence(name=name, records=records, poses=poses, velo_to_cam=velo_to_cam, meta=meta)
