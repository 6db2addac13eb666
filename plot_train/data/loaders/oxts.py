"""OXTS (GPS/IMU) records to camera poses, KITTI raw devkit convention.

Fact relied on (KITTI raw devkit, ``devkit/matlab/convertOxtsToPose.m``, ``latToScale.m`` and
``latlonToMercator.m``): the translation is a Mercator projection with earth radius 6378137 m and
scale s = cos(lat_0) taken from the *first* record, x = s * r * lon (rad), y = s * r *
ln(tan((90 + lat) * pi / 360)), z = altitude; the rotation is R = Rz(yaw) Ry(pitch) Rx(roll);
every pose is pre-multiplied by the inverse of the first pose, so pose 0 is the identity.
The 30 OXTS fields: lat lon alt roll pitch yaw vn ve vf vl vu ax ay az af al au wx wy wz wf wl wu
posacc velacc navstat numsats posmode velmode orimode.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from plot_train.data.loaders._io import FileFormatError, require_file

EARTH_RADIUS_M = 6378137.0
OXTS_FIELDS = (
    "lat", "lon", "alt", "roll", "pitch", "yaw", "vn", "ve", "vf", "vl", "vu", "ax", "ay", "az", "af", "al",
    "au", "wx", "wy", "wz", "wf", "wl", "wu", "posacc", "velacc", "navstat", "numsats", "posmode", "velmode",
    "orimode",
)


def read_oxts_lines(path: str | os.PathLike) -> np.ndarray:
    """Read an OXTS text file (one record per line: the tracking layout's ``oxts/NNNN.txt``,
    or one raw ``oxts/data/NNNNNNNNNN.txt``) as (T, 30) float64. Errors name the file and line."""
    path = require_file(path, "OXTS file")
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        parts = line.split()
        if len(parts) < 6:
            raise FileFormatError(path, f"line {n}", f"expected 30 OXTS values, found {len(parts)}")
        try:
            vals = [float(x) for x in parts[:30]]
        except ValueError as exc:
            raise FileFormatError(path, f"line {n}", f"not a number ({exc})") from None
        rows.append(vals + [np.nan] * (30 - len(vals)))
    if not rows:
        raise FileFormatError(path, None, "no OXTS records")
    return np.asarray(rows, dtype=np.float64)


def read_oxts_folder(folder: str | os.PathLike, frame_ids: list[int]) -> np.ndarray:
    """The raw layout's ``oxts/data/NNNNNNNNNN.txt`` files of ``frame_ids`` as (T, 30)."""
    folder = Path(folder)
    return np.concatenate([read_oxts_lines(folder / f"{i:010d}.txt")[:1] for i in frame_ids], axis=0)


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def oxts_to_imu_poses(oxts: np.ndarray) -> np.ndarray:
    """(T, >=6) OXTS records -> (T, 4, 4) IMU poses imu_t -> imu_0 (devkit convention above).

    Convention: the IMU frame is KITTI's x forward, y left, z up (metres); pose 0 is the identity.
    """
    oxts = np.asarray(oxts, dtype=np.float64)
    if oxts.ndim != 2 or oxts.shape[1] < 6 or len(oxts) == 0:
        raise ValueError(f"oxts must be (T, >=6), got {oxts.shape}")
    scale = np.cos(oxts[0, 0] * np.pi / 180.0)
    poses = np.zeros((len(oxts), 4, 4))
    first_inv = None
    for i, (lat, lon, alt, roll, pitch, yaw) in enumerate(oxts[:, :6]):
        tx = scale * lon * np.pi * EARTH_RADIUS_M / 180.0
        ty = scale * EARTH_RADIUS_M * np.log(np.tan((90.0 + lat) * np.pi / 360.0))
        T = np.eye(4)
        T[:3, :3] = _rot_z(yaw) @ _rot_y(pitch) @ _rot_x(roll)
        T[:3, 3] = (tx, ty, alt)
        if first_inv is None:
            first_inv = np.linalg.inv(T)
        poses[i] = first_inv @ T
    return poses


def imu_poses_to_camera(imu_poses: np.ndarray, imu_to_cam: np.ndarray) -> np.ndarray:
    """IMU poses imu_t -> imu_0 to camera poses cam_t -> cam_0 (both (T, 4, 4)).

    Convention: cam_t -> cam_0 = imu_to_cam @ (imu_t -> imu_0) @ cam_to_imu, with ``imu_to_cam``
    the (4, 4) rigid transform from IMU coordinates into the camera frame (x right, y down, z forward).
    """
    cam_to_imu = np.linalg.inv(imu_to_cam)
    return np.einsum("ij,tjk,kl->til", imu_to_cam, imu_poses, cam_to_imu)
