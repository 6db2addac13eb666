"""Small readers shared by the loaders: images, ``KEY: values`` text files, numbered frame folders.

Every error names the file and, where there is one, the field, so a user with a broken download
knows which file to fix.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".ppm", ".tif", ".tiff")


class FileFormatError(ValueError):
    """A file exists but a field in it is missing or malformed. ``path`` and ``field`` say where."""

    def __init__(self, path: str | os.PathLike, field: str | None, message: str):
        self.path = Path(path)
        self.field = field
        where = f"{self.path}" + (f", field {field!r}" if field else "")
        super().__init__(f"{where}: {message}")


def require_file(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path; FileNotFoundError naming ``what`` and the path when it is not a file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    return path


def require_dir(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path; FileNotFoundError naming ``what`` and the path when it is not a folder."""
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{what} not found: {path}")
    return path


def read_image_rgb(path: str | os.PathLike) -> np.ndarray:
    """Read an image file as (H, W, 3) uint8 RGB (grey images are repeated to 3 channels)."""
    import cv2

    path = require_file(path, "image")
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise FileFormatError(path, None, "not a readable image")
    return np.ascontiguousarray(bgr[:, :, ::-1])


def read_key_values(path: str | os.PathLike) -> dict[str, str]:
    """Parse a text file of ``KEY: v1 v2 ...`` (or ``KEY v1 v2 ...``) lines into {KEY: 'v1 v2 ...'}.

    This covers the KITTI raw calibration files (``calib_cam_to_cam.txt``: ``P_rect_02: ...``), the
    KITTI object / tracking calibration (``P2: ...``, tracking's ``R_rect ...`` without a colon) and
    KITTI-360's ``perspective.txt``. Blank lines are skipped; values stay text until asked for.
    """
    path = require_file(path, "calibration file")
    out: dict[str, str] = {}
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if not line:
            continue
        if ":" in line.split()[0]:
            key, _, value = line.partition(":")
        else:
            key, _, value = line.partition(" ")
        out[key.strip()] = value.strip()
    return out


def get_matrix(values: dict[str, str], path: str | os.PathLike, keys: str | tuple[str, ...],
               shape: tuple[int, ...]) -> np.ndarray:
    """The float64 array of the first of ``keys`` present in ``values``, reshaped to ``shape``.

    Raises FileFormatError naming the file and the field when no key is present or the value does
    not hold exactly prod(shape) numbers.
    """
    keys = (keys,) if isinstance(keys, str) else tuple(keys)
    for key in keys:
        if key in values:
            try:
                arr = np.array([float(x) for x in values[key].split()], dtype=np.float64)
            except ValueError as exc:
                raise FileFormatError(path, key, f"not a list of numbers ({exc})") from None
            if arr.size != int(np.prod(shape)):
                raise FileFormatError(path, key, f"expected {int(np.prod(shape))} numbers, found {arr.size}")
            return arr.reshape(shape)
    raise FileFormatError(path, " or ".join(keys), "missing")


def numbered_files(folder: str | os.PathLike, suffixes: tuple[str, ...], what: str) -> list[tuple[int, Path]]:
    """Files of ``folder`` whose stem is an integer (``0000000012.png``), as sorted (index, path).

    Raises FileNotFoundError when the folder is missing or holds no such file.
    """
    folder = require_dir(folder, what)
    items = []
    for p in folder.iterdir():
        if p.suffix.lower() in suffixes and p.stem.isdigit():
            items.append((int(p.stem), p))
    if not items:
        raise FileNotFoundError(f"{what}: no numbered {'/'.join(suffixes)} files in {folder}")
    items.sort()
    return items


def rigid(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The (4, 4) homogeneous matrix [R t; 0 0 0 1]."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t).reshape(3)
    return T


def to4x4(M: np.ndarray) -> np.ndarray:
    """A (3, 4) or (3, 3) transform as (4, 4) homogeneous."""
    T = np.eye(4)
    T[: M.shape[0], : M.shape[1]] = M
    return T
