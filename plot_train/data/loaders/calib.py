"""Calibration of one rectified KITTI camera, read from any of the KITTI layouts.

Convention (KITTI raw devkit ``readme.txt``; object devkit ``readme.txt``):
    Velodyne x forward, y left, z up; camera x right, y down, z forward; metres.
    A Velodyne point X_v reaches pixel (u, v) of rectified camera c as
        [u w, v w, w]^T = P_rect_0c @ R_rect_00 @ Tr_velo_to_cam @ [X_v; 1]
    with R_rect_00 and Tr_velo_to_cam padded to 4 x 4. The rectified cameras share one rotation;
    P_rect_0c = K [I | t_c] with t_c = K^-1 P_rect_0c[:, 3] the offset from rectified camera 0 to
    camera c. "This camera's frame" below is rectified camera 0's frame moved by t_c, so that
    K @ X_cam projects exactly as P_rect_0c does and w is the depth along the camera's z axis.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plot_train.data.loaders._io import get_matrix, read_key_values, rigid, to4x4


@dataclass
class CameraCalib:
    """KITTI calibration of one rectified camera (see module docstring for the frames).

    P (3, 4): projection of rectified camera c (P_rect_0c, or P2 in the object / tracking layout);
    R_rect (3, 3): R_rect_00 / R0_rect; Tr_velo_to_cam (3, 4): Velodyne -> unrectified camera 0;
    Tr_imu_to_velo (3, 4) or None: IMU -> Velodyne.
    """

    P: np.ndarray
    R_rect: np.ndarray
    Tr_velo_to_cam: np.ndarray
    Tr_imu_to_velo: np.ndarray | None = None

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsics of the rectified camera (pixels)."""
        return np.array(self.P[:, :3], dtype=np.float64)

    @property
    def p2_offset(self) -> np.ndarray:
        """The column P[:, 3] (what Frame.p2_offset holds)."""
        return np.array(self.P[:, 3], dtype=np.float64)

    @property
    def rect_to_cam_offset(self) -> np.ndarray:
        """t_c = K^-1 P[:, 3] (metres): rectified camera 0 -> this camera is x + t_c."""
        return np.linalg.solve(self.K, self.P[:, 3])

    def rect_to_cam(self) -> np.ndarray:
        """(4, 4) rectified camera 0 frame -> this camera's frame (a pure translation)."""
        return rigid(np.eye(3), self.rect_to_cam_offset)

    def velo_to_cam(self) -> np.ndarray:
        """(4, 4) Velodyne -> this camera's frame: rect_to_cam @ R_rect @ Tr_velo_to_cam."""
        return self.rect_to_cam() @ to4x4(self.R_rect) @ to4x4(self.Tr_velo_to_cam)

    def imu_to_cam(self) -> np.ndarray | None:
        """(4, 4) IMU -> this camera's frame, or None when Tr_imu_to_velo is unknown."""
        if self.Tr_imu_to_velo is None:
            return None
        return self.velo_to_cam() @ to4x4(self.Tr_imu_to_velo)


def read_raw_calib(day_dir: str | os.PathLike, camera: int = 2) -> CameraCalib:
    """Read a KITTI raw day's calibration for camera ``camera`` (0-3).

    Files: ``calib_cam_to_cam.txt`` (P_rect_0c, R_rect_00), ``calib_velo_to_cam.txt`` (R, T) and,
    when present, ``calib_imu_to_velo.txt`` (R, T). Errors name the file and the field.
    """
    day = Path(day_dir)
    c2c_path = day / "calib_cam_to_cam.txt"
    c2c = read_key_values(c2c_path)
    P = get_matrix(c2c, c2c_path, f"P_rect_0{camera}", (3, 4))
    R_rect = get_matrix(c2c, c2c_path, "R_rect_00", (3, 3))
    v2c_path = day / "calib_velo_to_cam.txt"
    v2c = read_key_values(v2c_path)
    Tr_velo = np.hstack([get_matrix(v2c, v2c_path, "R", (3, 3)), get_matrix(v2c, v2c_path, "T", (3, 1))])
    i2v_path = day / "calib_imu_to_velo.txt"
    Tr_imu = None
    if i2v_path.is_file():
        i2v = read_key_values(i2v_path)
        Tr_imu = np.hstack([get_matrix(i2v, i2v_path, "R", (3, 3)), get_matrix(i2v, i2v_path, "T", (3, 1))])
    return CameraCalib(P=P, R_rect=R_rect, Tr_velo_to_cam=Tr_velo, Tr_imu_to_velo=Tr_imu)


def read_object_calib(path: str | os.PathLike, camera: int = 2) -> CameraCalib:
    """Read a KITTI object (``P2:``, ``R0_rect:``, ``Tr_velo_to_cam:``, ``Tr_imu_to_velo:``) or
    tracking (``R_rect``, ``Tr_velo_cam``, ``Tr_imu_velo``, no colons) calibration file.

    Errors name the file and the field. (A private twin of the geometry helper's
    ``plot_train.data.kitti.calib.read_calib_file`` that also keeps the tracking spelling and
    returns the loaders' CameraCalib.)
    """
    path = Path(path)
    kv = read_key_values(path)
    P = get_matrix(kv, path, f"P{camera}", (3, 4))
    R_rect = get_matrix(kv, path, ("R0_rect", "R_rect"), (3, 3))
    Tr_velo = get_matrix(kv, path, ("Tr_velo_to_cam", "Tr_velo_cam"), (3, 4))
    Tr_imu = None
    if "Tr_imu_to_velo" in kv or "Tr_imu_velo" in kv:
        Tr_imu = get_matrix(kv, path, ("Tr_imu_to_velo", "Tr_imu_velo"), (3, 4))
    return CameraCalib(P=P, R_rect=R_rect, Tr_velo_to_cam=Tr_velo, Tr_imu_to_velo=Tr_imu)
