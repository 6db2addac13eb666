"""KITTI calibration files (object ``calib/*.txt`` and tracking ``calib/*.txt``).

Format: one matrix per line, ``NAME: v1 v2 ...`` row-major:
    P0, P1, P2, P3      (3, 4) projection matrices of cameras 0-3 from the rectified frame of
                        camera 0 to each camera's image (pixels).
    R0_rect             (3, 3) rectifying rotation of camera 0.
    Tr_velo_to_cam      (3, 4) Velodyne -> (unrectified) camera 0, metres.
    Tr_imu_to_velo      (3, 4) IMU -> Velodyne, metres (optional).
Tracking calib files spell them ``R_rect``, ``Tr_velo_cam``, ``Tr_imu_velo``, sometimes without
the colon; both spellings are read. Other lines (e.g. blank) are ignored.

Convention:
    Labels live in the rectified camera-0 frame ("rect": x right, y down, z forward, metres).
    ``x_rect = R0_rect @ (Tr_velo_to_cam @ [x_velo; 1])`` (KITTI devkit ``readme.txt``).
    ``P2 = K [I | t]`` with ``K = P2[:, :3]`` and ``t = K^-1 P2[:, 3]`` (the ``p2_offset``,
    metres, ~ (0.06, 0, 0) on KITTI): camera 2's own frame is ``x_cam2 = x_rect + p2_offset``
    and ``P2 @ [x_rect; 1] = K @ x_cam2``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from plot_train.data.atomic import atomic_write_text
from plot_train.data.kitti._parse import KittiFormatError, parse_float, read_lines, where

_SHAPES = {"P0": (3, 4), "P1": (3, 4), "P2": (3, 4), "P3": (3, 4), "R0_rect": (3, 3),
           "Tr_velo_to_cam": (3, 4), "Tr_imu_to_velo": (3, 4)}
_ALIASES = {"R_rect": "R0_rect", "R0": "R0_rect", "Tr_velo_cam": "Tr_velo_to_cam",
            "Tr_imu_velo": "Tr_imu_to_velo"}
_REQUIRED = ("P0", "P1", "P2", "P3", "R0_rect", "Tr_velo_to_cam")


@dataclass
class KittiCalib:
    """One KITTI calibration (see the module docstring for frames and units)."""

    P0: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    P3: np.ndarray
    R0_rect: np.ndarray
    Tr_velo_to_cam: np.ndarray
    Tr_imu_to_velo: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name, shape in _SHAPES.items():
            value = getattr(self, name)
            if value is None and name == "Tr_imu_to_velo":
                continue
            arr = np.asarray(value, dtype=np.float64)
            if arr.size != shape[0] * shape[1]:
                raise ValueError(f"KittiCalib.{name}: expected shape {shape}, got {arr.shape}")
            setattr(self, name, arr.reshape(shape))

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsics of camera 2: ``P2[:, :3]`` (pixels)."""
        return self.P2[:, :3].copy()

    @property
    def p2_offset(self) -> np.ndarray:
        """(3,) metres: ``K^-1 P2[:, 3]``, camera 2's position offset (x_cam2 = x_rect + offset)."""
        return np.linalg.solve(self.K, self.P2[:, 3])

    @property
    def velo_to_rect_matrix(self) -> np.ndarray:
        """(4, 4) homogeneous Velodyne -> rectified camera-0 transform, R0_rect @ Tr_velo_to_cam."""
        R0 = np.eye(4)
        R0[:3, :3] = self.R0_rect
        Tr = np.eye(4)
        Tr[:3, :] = self.Tr_velo_to_cam
        return R0 @ Tr


def read_calib_file(path: str | os.PathLike) -> KittiCalib:
    """Parse a KITTI object or tracking calibration file.

    Raises :class:`KittiFormatError` naming the file, line and matrix for a wrong count or a bad
    number, or the file and matrix for a missing required one (P0-P3, R0_rect, Tr_velo_to_cam).
    """
    found: dict[str, np.ndarray] = {}
    for i, line in enumerate(read_lines(path), start=1):
        tok = line.split()
        if not tok:
            continue
        name = tok[0].rstrip(":")
        if ":" in name:  # e.g. "P2:1.0" without a space
            name, first = name.split(":", 1)
            tok = [name, first] + tok[1:]
        name = _ALIASES.get(name, name)
        if name not in _SHAPES:
            continue
        shape = _SHAPES[name]
        values = tok[1:]
        if len(values) != shape[0] * shape[1]:
            raise KittiFormatError(f"{where(path, i)}: field '{name}' has {len(values)} numbers, "
                                   f"expected {shape[0] * shape[1]}")
        found[name] = np.array([parse_float(v, path, i, f"{name}[{k}]") for k, v in enumerate(values)]
                               ).reshape(shape)
    missing = [n for n in _REQUIRED if n not in found]
    if missing:
        raise KittiFormatError(f"{where(path)}: field {missing[0]!r} missing "
                               f"(needs {', '.join(_REQUIRED)})")
    return KittiCalib(**{n: found[n] for n in _REQUIRED}, Tr_imu_to_velo=found.get("Tr_imu_to_velo"))


def write_calib_file(path: str | os.PathLike, calib: KittiCalib) -> None:
    """Write ``calib`` in the KITTI object layout (``NAME: %.12e ...``), atomically."""
    lines = []
    for name in ("P0", "P1", "P2", "P3", "R0_rect", "Tr_velo_to_cam", "Tr_imu_to_velo"):
        value = getattr(calib, name)
        if value is None:
            continue
        lines.append(f"{name}: " + " ".join(f"{v:.12e}" for v in np.asarray(value).reshape(-1)))
    atomic_write_text(path, "\n".join(lines) + "\n")


def velo_to_rect(points: np.ndarray, calib: KittiCalib) -> np.ndarray:
    """Velodyne points (N, 3) (or (N, >=3), extra columns ignored) -> rectified camera-0 frame (N, 3)."""
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] < 3:
        raise ValueError(f"points: expected shape (N, 3), got {P.shape}")
    M = calib.velo_to_rect_matrix
    return P[:, :3] @ M[:3, :3].T + M[:3, 3]


def rect_to_velo(points: np.ndarray, calib: KittiCalib) -> np.ndarray:
    """Rectified camera-0 points (N, 3) -> Velodyne frame (N, 3); inverse of :func:`velo_to_rect`."""
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"points: expected shape (N, 3), got {P.shape}")
    M = np.linalg.inv(calib.velo_to_rect_matrix)
    return P @ M[:3, :3].T + M[:3, 3]


def rect_to_image(points: np.ndarray, calib: KittiCalib) -> tuple[np.ndarray, np.ndarray]:
    """Project rectified points (N, 3) with P2: returns (uv (N, 2) pixels, depth (N,) in camera 2).

    Same as ``project_points(points + calib.p2_offset, calib.K)``; uv is NaN for depth <= 0.
    """
    from plot_train.geometry.camera import project_points

    P = np.asarray(points, dtype=np.float64)
    return project_points(P + calib.p2_offset, calib.K)


__all__ = ["KittiCalib", "KittiFormatError", "read_calib_file", "write_calib_file", "velo_to_rect",
           "rect_to_velo", "rect_to_image"]
