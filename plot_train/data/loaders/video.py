"""Generic video: a folder of frames or a video file (OpenCV), with given or estimated intrinsics.

Intrinsics, first that applies:
    * ``K`` (3, 3) given, or ``intrinsics=(fx, fy, cx, cy)`` in pixels;
    * ``k_file``: a text file holding 9 numbers (row-major K), 4 numbers (fx fy cx cy), or a
      KITTI-style ``P2:`` / ``K:`` line;
    * otherwise a stated default guess: fx = fy = 1.2 * max(W, H), principal point at the image
      centre ((W - 1) / 2, (H - 1) / 2). 1.2 * max(W, H) is COLMAP's default focal prior (a
      ~45 degree field of view across the longer side); for KITTI (1242 wide, f = 721) it is
      about 2x too long, so pass real intrinsics when you have them or let a depth model
      estimate K (``DepthEstimator.estimate(frame, estimate_intrinsics=True)``).

Frames are keyed (name, position) with position 0.. in time order; timestamps position / fps
(fps from the video file, or the ``fps`` argument, default 10). Folder frames are sorted by
their names, numbers compared as numbers (``frame2.png`` before ``frame10.png``).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from plot_train.data.loaders._io import IMAGE_SUFFIXES, FileFormatError, read_image_rgb, require_file
from plot_train.data.loaders.source import FrameRecord, FrameSequence

DEFAULT_FOCAL_FACTOR = 1.2
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg")


def default_intrinsics(width: int, height: int) -> np.ndarray:
    """The stated default guess K: f = 1.2 * max(W, H), principal point at the image centre."""
    f = DEFAULT_FOCAL_FACTOR * max(width, height)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def intrinsics_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """(3, 3) K from focal lengths and principal point (pixels)."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=np.float64)


def read_k_file(path: str | os.PathLike) -> np.ndarray:
    """K from a text file: 9 numbers (row-major 3x3), 4 numbers (fx fy cx cy), or a ``P2:`` (3x4)
    / ``K:`` (3x3) line of a KITTI-style file. Errors name the file."""
    path = require_file(path, "intrinsics file")
    text = path.read_text()
    for line in text.splitlines():
        key, _, rest = line.partition(":")
        if key.strip() in ("P2", "P_rect_02", "P_rect_00", "K"):
            vals = rest.split()
            try:
                arr = np.array([float(v) for v in vals])
            except ValueError:
                raise FileFormatError(path, key.strip(), "not a list of numbers") from None
            if arr.size == 12:
                return arr.reshape(3, 4)[:, :3].copy()
            if arr.size == 9:
                return arr.reshape(3, 3)
            raise FileFormatError(path, key.strip(), f"expected 9 or 12 numbers, found {arr.size}")
    try:
        arr = np.array([float(v) for v in text.replace(",", " ").split()])
    except ValueError:
        raise FileFormatError(path, None, "expected 9 numbers (K), 4 numbers (fx fy cx cy) or a 'P2:' line") from None
    if arr.size == 9:
        return arr.reshape(3, 3)
    if arr.size == 4:
        return intrinsics_matrix(*arr)
    raise FileFormatError(path, None, f"expected 9 or 4 numbers, found {arr.size}")


def _natural_key(p: Path) -> list:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p.name)]


def _resolve_K(K, intrinsics, k_file, width: int, height: int) -> tuple[np.ndarray, str]:
    if K is not None:
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3):
            raise ValueError(f"K must be (3, 3), got {K.shape}")
        return K, "given"
    if intrinsics is not None:
        if len(intrinsics) != 4:
            raise ValueError(f"intrinsics must be (fx, fy, cx, cy), got {intrinsics!r}")
        return intrinsics_matrix(*map(float, intrinsics)), "given"
    if k_file is not None:
        return read_k_file(k_file), f"file:{k_file}"
    return default_intrinsics(width, height), "default-1.2max"


def _video_reader(path: Path):
    """A load_images callable that decodes consecutive frames of a video file with one seek."""

    def load(records: list[FrameRecord]) -> list[np.ndarray]:
        import cv2

        if not records:
            return []
        wanted = [r.key[1] for r in records]
        cap = cv2.VideoCapture(str(path))
        try:
            lo, hi = min(wanted), max(wanted)
            cap.set(cv2.CAP_PROP_POS_FRAMES, lo)
            got: dict[int, np.ndarray] = {}
            for idx in range(lo, hi + 1):
                ok, bgr = cap.read()
                if not ok:
                    raise FileFormatError(path, f"frame {idx}", "could not be decoded")
                if idx in wanted:
                    got[idx] = np.ascontiguousarray(bgr[:, :, ::-1])
        finally:
            cap.release()
        return [got[i] for i in wanted]

    return load


def load_video(path: str | os.PathLike, *, K: np.ndarray | None = None,
               intrinsics: tuple[float, float, float, float] | None = None,
               k_file: str | os.PathLike | None = None, fps: float | None = None,
               name: str | None = None, stride: int = 1, max_frames: int | None = None) -> FrameSequence:
    """Index a folder of frames or a video file as a FrameSequence (intrinsics: module docstring).

    ``stride`` keeps every stride-th frame (keys keep the original position), ``max_frames`` caps
    the count. ``meta['intrinsics_source']`` says whether K was given, read or the default guess.
    """
    path = Path(path)
    name = name or path.stem
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    if path.is_dir():
        files = sorted((p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES), key=_natural_key)
        if not files:
            raise FileNotFoundError(f"no image files ({'/'.join(IMAGE_SUFFIXES)}) in {path}")
        first = read_image_rgb(files[0])
        h, w = first.shape[:2]
        Kmat, source = _resolve_K(K, intrinsics, k_file, w, h)
        fps = float(fps or 10.0)
        positions = list(range(0, len(files), stride))[:max_frames]
        records = [FrameRecord(key=(name, i), image_path=files[i], K=Kmat, timestamp=i / fps) for i in positions]
        return FrameSequence(name=name, records=records,
                             meta={"layout": "video", "path": path, "intrinsics_source": source, "fps": fps})
    import cv2

    path = require_file(path, "video file")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise FileFormatError(path, None, "OpenCV cannot open this video")
    try:
        w = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        h = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        file_fps = cap.get(cv2.CAP_PROP_FPS)
        n = 0
        while cap.grab():  # the container's frame count can be wrong: count by grabbing
            n += 1
    finally:
        cap.release()
    if n == 0:
        raise FileFormatError(path, None, "no decodable frames")
    Kmat, source = _resolve_K(K, intrinsics, k_file, w, h)
    fps = float(fps or (file_fps if file_fps and file_fps > 0 else 10.0))
    positions = list(range(0, n, stride))[:max_frames]
    records = [FrameRecord(key=(name, i), image_path=None, K=Kmat, timestamp=i / fps) for i in positions]
    return FrameSequence(name=name, records=records, load_images=_video_reader(path),
                         meta={"layout": "video", "path": path, "intrinsics_source": source, "fps": fps})
