"""Writers of tiny datasets in the real KITTI / KITTI-360 file formats, for the loader tests."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

# The real 2011_09_26 calibration values (calib_cam_to_cam.txt / calib_velo_to_cam.txt of that day).
P_RECT_02 = np.array([[7.215377e02, 0.0, 6.095593e02, 4.485728e01],
                      [0.0, 7.215377e02, 1.728540e02, 2.163791e-01],
                      [0.0, 0.0, 1.0, 2.745884e-03]])
R_RECT_00 = np.array([[9.999239e-01, 9.837760e-03, -7.445048e-03],
                      [-9.869795e-03, 9.999421e-01, -4.278459e-03],
                      [7.402527e-03, 4.351614e-03, 9.999631e-01]])
VELO_R = np.array([[7.533745e-03, -9.999714e-01, -6.166020e-04],
                   [1.480249e-02, 7.280733e-04, -9.998902e-01],
                   [9.998621e-01, 7.523790e-03, 1.480755e-02]])
VELO_T = np.array([-4.069766e-03, -7.631618e-02, -2.717806e-01])
IMU_R = np.array([[9.999976e-01, 7.553071e-04, -2.035826e-03],
                  [-7.854027e-04, 9.998898e-01, -1.482298e-02],
                  [2.024406e-03, 1.482454e-02, 9.998881e-01]])
IMU_T = np.array([-8.086759e-01, 3.195559e-01, -7.997231e-01])


def fmt(a) -> str:
    return " ".join(f"{v:.12e}" for v in np.asarray(a, np.float64).ravel())


def shared_data() -> Path:
    """The shared KITTI samples: $PLOT_TRAIN_SHARED_DATA, else <repo>/../shared/data."""
    env = os.environ.get("PLOT_TRAIN_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared" / "data"


def frame_image(tag: int, width: int = 64, height: int = 32) -> np.ndarray:
    """An RGB image whose red channel is ``tag % 256`` and green ``tag // 256``: its identity."""
    img = np.zeros((height, width, 3), np.uint8)
    img[..., 0] = tag % 256
    img[..., 1] = tag // 256
    return img


def image_tag(rgb: np.ndarray) -> int:
    return int(rgb[0, 0, 0]) + 256 * int(rgb[0, 0, 1])


def write_png(path: Path, rgb: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), rgb[:, :, ::-1])


def write_raw_day(day: Path) -> None:
    day.mkdir(parents=True, exist_ok=True)
    (day / "calib_cam_to_cam.txt").write_text(
        "calib_time: 09-Jan-2012 13:57:47\n"
        f"R_rect_00: {fmt(R_RECT_00)}\nP_rect_00: {fmt(np.hstack([P_RECT_02[:, :3], np.zeros((3, 1))]))}\n"
        f"P_rect_02: {fmt(P_RECT_02)}\n")
    (day / "calib_velo_to_cam.txt").write_text(f"calib_time: x\nR: {fmt(VELO_R)}\nT: {fmt(VELO_T)}\n")
    (day / "calib_imu_to_velo.txt").write_text(f"calib_time: x\nR: {fmt(IMU_R)}\nT: {fmt(IMU_T)}\n")


def write_raw_drive(day: Path, drive: str, frames: range, tag_base: int = 0, oxts: np.ndarray | None = None) -> Path:
    d = day / drive
    for i in frames:
        write_png(d / "image_02" / "data" / f"{i:010d}.png", frame_image(tag_base + i))
    if oxts is not None:
        for i, row in zip(frames, oxts):
            p = d / "oxts" / "data" / f"{i:010d}.txt"
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(" ".join(repr(float(v)) for v in row) + "\n")
    return d


def oxts_straight(n: int, speed: float, yaw: float, lat0: float = 49.0, lon0: float = 8.4, dt: float = 0.1) -> np.ndarray:
    """OXTS records of a vehicle driving straight at ``speed`` m/s with heading ``yaw`` (rad, east = 0).

    Inverse of the devkit's Mercator projection (scale from lat0): x = s r lon, y = s r ln tan(...).
    """
    r = 6378137.0
    s = np.cos(np.radians(lat0))
    x0 = s * r * np.radians(lon0)
    y0 = s * r * np.log(np.tan(np.pi / 4 + np.radians(lat0) / 2))
    rows = []
    for t in range(n):
        d = speed * dt * t
        x, y = x0 + d * np.cos(yaw), y0 + d * np.sin(yaw)
        lon = np.degrees(x / (s * r))
        lat = np.degrees(2 * np.arctan(np.exp(y / (s * r))) - np.pi / 2)
        row = np.zeros(30)
        row[:6] = (lat, lon, 100.0, 0.0, 0.0, yaw)
        row[8] = speed
        rows.append(row)
    return np.array(rows)
