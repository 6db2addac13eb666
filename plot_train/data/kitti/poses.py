"""KITTI odometry-style pose files: one 3x4 matrix per line (12 numbers, row-major).

Convention: line t holds ``T_cam_t_to_cam_0`` (KITTI odometry ``poses/XX.txt``): it maps a point
in camera t's frame to camera 0's (the first frame's) frame, ``p_0 = T[:3, :3] @ p_t + T[:3, 3]``,
metres, frames as the rectified camera (x right, y down, z forward).
"""

from __future__ import annotations

import os

import numpy as np

from plot_train.data.atomic import atomic_write_text
from plot_train.data.kitti._parse import KittiFormatError, parse_float, read_lines, where


def read_poses(path: str | os.PathLike) -> np.ndarray:
    """(T, 4, 4) float64 homogeneous poses, cam_t -> cam_0 (blank lines skipped).

    Raises :class:`KittiFormatError` naming file, line and field (``T[r][c]``) for bad input.
    """
    rows = []
    for i, line in enumerate(read_lines(path), start=1):
        tok = line.split()
        if not tok:
            continue
        if len(tok) != 12:
            raise KittiFormatError(f"{where(path, i)}: expected 12 numbers (3x4 pose), got {len(tok)}")
        rows.append([parse_float(t, path, i, f"T[{k // 4}][{k % 4}]") for k, t in enumerate(tok)])
    T = np.tile(np.eye(4), (len(rows), 1, 1))
    if rows:
        T[:, :3, :] = np.asarray(rows).reshape(-1, 3, 4)
    return T


def write_poses(path: str | os.PathLike, poses: np.ndarray) -> None:
    """Write (T, 4, 4) or (T, 3, 4) poses (cam_t -> cam_0) with ``%.9e``, atomically."""
    P = np.asarray(poses, dtype=np.float64)
    if P.ndim != 3 or P.shape[1:] not in ((4, 4), (3, 4)):
        raise ValueError(f"poses: expected shape (T, 4, 4) or (T, 3, 4), got {P.shape}")
    if not np.all(np.isfinite(P)):
        bad = int(np.flatnonzero(~np.isfinite(P).reshape(len(P), -1).all(1))[0])
        raise ValueError(f"poses: pose {bad} has non-finite entries")
    lines = [" ".join(f"{v:.9e}" for v in T[:3, :].reshape(-1)) for T in P]
    atomic_write_text(path, "".join(line + "\n" for line in lines))


__all__ = ["KittiFormatError", "read_poses", "write_poses"]
