"""Read a synthetic world folder back: Frames, Windows and the exact ground truth.

The generic KITTI loaders (:mod:`plot_train.data.loaders`) read the same folders as KITTI;
this module adds what only the synthetic world has (poses, tracks, depth, instances) for tests,
simulated perception and the labeler's evaluation. Layout: :mod:`plot_train.data.synthetic.writer`.

Frame keys are (sequence name, frame index), e.g. ("0003", 42); ``resolve_key`` also accepts
keys of the object layout ("object", i) / ("training", i) and drive-style names that end in the
sequence digits (e.g. "synthetic_drive_0003_sync").
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from plot_train.data.frames import Frame, Window


@dataclass
class SequenceTruth:
    """Exact truth of one sequence (T frames, N agents); camera frames are KITTI rect of camera t.

    ``poses`` (T, 4, 4) cam_t -> cam_0; ``K`` (3, 3); ``track_ids`` (N,); ``classes`` / ``kinds``
    (N,) str; ``dims`` (N, 3) h w l; ``box7`` (T, N, 7) [x, y, z, h, w, l, ry] in camera t;
    ``bbox`` (T, N, 4) visible-mask 2D box; ``visible_px`` / ``amodal_px`` (T, N); ``truncation``,
    ``occlusion``, ``written`` (T, N) (0 not labeled, 1 labeled, 2 DontCare); ``moving`` (N,) bool;
    ``speed`` (T, N) m/s; ``labels`` {frame: [(track_id, KittiObject)]} as in label_02.txt.
    Per-frame images are read lazily with :meth:`depth`, :meth:`instance`, :meth:`image`.
    """

    root: Path
    name: str
    poses: np.ndarray
    K: np.ndarray
    track_ids: np.ndarray
    classes: np.ndarray
    kinds: np.ndarray
    dims: np.ndarray
    box7: np.ndarray
    bbox: np.ndarray
    visible_px: np.ndarray
    amodal_px: np.ndarray
    truncation: np.ndarray
    occlusion: np.ndarray
    written: np.ndarray
    moving: np.ndarray
    speed: np.ndarray
    labels: dict

    @property
    def frames(self) -> int:
        return int(self.poses.shape[0])

    @property
    def seq_dir(self) -> Path:
        return self.root / "sequences" / self.name

    def depth(self, t: int) -> np.ndarray:
        """(H, W) float32 metres along the camera axis, 0 = sky / invalid."""
        return _read_depth(str(self.seq_dir / "depth" / f"{t:06d}.npy"))

    def instance(self, t: int) -> np.ndarray:
        """(H, W) int64 instance ids: 0 background, track_id + 1 for objects."""
        return _read_instance(str(self.seq_dir / "instance" / f"{t:06d}.png"))

    def image(self, t: int) -> np.ndarray:
        """(H, W, 3) uint8 RGB."""
        return read_rgb(self.seq_dir / "image_02" / f"{t:06d}.png")

    def index_of_track(self, track_id: int) -> int:
        hits = np.nonzero(self.track_ids == track_id)[0]
        if not len(hits):
            raise KeyError(f"{self.seq_dir}: no track {track_id}")
        return int(hits[0])


def read_rgb(path: str | Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise FileNotFoundError(f"cannot read image {path}")
    return np.ascontiguousarray(img[:, :, ::-1])


def _mtime(path: str) -> int:
    import os

    try:
        return os.stat(path).st_mtime_ns
    except FileNotFoundError:
        raise FileNotFoundError(f"missing synthetic world file {path}") from None


@lru_cache(maxsize=64)
def _read_depth_cached(path: str, mtime: int) -> np.ndarray:
    d = np.load(path).astype(np.float32)
    d.setflags(write=False)
    return d


def _read_depth(path: str) -> np.ndarray:
    return _read_depth_cached(path, _mtime(path))


def _read_instance(path: str) -> np.ndarray:
    return _read_instance_cached(path, _mtime(path))


@lru_cache(maxsize=64)
def _read_instance_cached(path: str, mtime: int) -> np.ndarray:
    import cv2

    m = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if m is None:
        raise FileNotFoundError(f"cannot read instance map {path}")
    m = m.astype(np.int64)
    m.setflags(write=False)
    return m


def list_sequences(root: str | Path) -> list[str]:
    """Names of the sequences under ``root/sequences`` (sorted)."""
    d = Path(root) / "sequences"
    if not d.is_dir():
        raise FileNotFoundError(f"{root}: not a synthetic world folder (no sequences/ inside)")
    return sorted(p.name for p in d.iterdir() if p.is_dir())


@lru_cache(maxsize=32)
def _load_truth(root: str, name: str, mtime: int) -> SequenceTruth:
    from plot_train.data.kitti.poses import read_poses
    from plot_train.data.kitti.tracking import read_tracking_labels

    seq = Path(root) / "sequences" / name
    if not seq.is_dir():
        raise FileNotFoundError(f"{root}: no sequence {name!r} (have {list_sequences(root)})")
    with np.load(seq / "gt.npz") as z:
        g = {k: z[k] for k in z.files}
    motion = json.loads((seq / "motion.json").read_text())
    fps = float(motion.get("fps", 10.0))
    ids = g["track_ids"]
    moving = np.array([bool(motion["tracks"][str(int(i))]["moving"]) for i in ids], bool)
    T = g["box7"].shape[0]
    speed = np.zeros((T, len(ids)))
    for j, i in enumerate(ids):
        speed[:, j] = motion["tracks"][str(int(i))]["speed"]
    del fps
    return SequenceTruth(
        root=Path(root), name=name, poses=read_poses(seq / "poses.txt"), K=g["K"], track_ids=ids,
        classes=g["classes"], kinds=g["kinds"], dims=g["dims"], box7=g["box7"], bbox=g["bbox"],
        visible_px=g["visible_px"], amodal_px=g["amodal_px"], truncation=g["truncation"],
        occlusion=g["occlusion"], written=g["written"], moving=moving, speed=speed,
        labels=read_tracking_labels(seq / "label_02.txt"),
    )


def load_truth(root: str | Path, sequence: str) -> SequenceTruth:
    """The ground truth of ``sequence`` (cached per process and file version; do not modify arrays)."""
    root = str(Path(root).resolve())
    gt = Path(root) / "sequences" / str(sequence) / "gt.npz"
    if not gt.is_file():
        raise FileNotFoundError(f"{root}: no sequence {sequence!r} with ground truth (have {list_sequences(root)})")
    return _load_truth(root, str(sequence), _mtime(str(gt)))


def load_synthetic_sequence(root: str | Path, sequence: str, frames: slice | list[int] | None = None
                            ) -> tuple[list[Frame], SequenceTruth]:
    """Frames of ``sequence`` (all, or the given indices / slice) and its ground truth.

    Frame keys are (sequence, index); timestamps index / fps; K from the sequence's calib.
    """
    gt = load_truth(root, sequence)
    idx = list(range(gt.frames))
    if frames is not None:
        idx = idx[frames] if isinstance(frames, slice) else [int(i) for i in frames]
    fps = 10.0
    out = [Frame(image=gt.image(t), K=gt.K.copy(), key=(gt.name, t), timestamp=t / fps) for t in idx]
    return out, gt


def sequence_windows(root: str | Path, sequence: str, size: int = 20, min_last: int = 5) -> list[Window]:
    """PLOT's non-overlapping ``size``-frame windows over a sequence.

    Policy as :mod:`plot_train.data.loaders.windows`: a remainder shorter than ``min_last`` is
    merged into the previous window; a sequence shorter than ``size`` is one window.
    """
    frames, gt = load_synthetic_sequence(root, sequence)
    n = len(frames)
    spans = [(s, min(s + size, n)) for s in range(0, n, size)]
    if len(spans) > 1 and spans[-1][1] - spans[-1][0] < min_last:
        last = spans.pop()
        spans[-1] = (spans[-1][0], last[1])
    return [Window(sequence=gt.name, frames=frames[a:b], keyframe=None) for a, b in spans]


def object_mapping(root: str | Path) -> list[tuple[str, int]]:
    """(sequence, frame) of every object-layout frame i, via the devkit mapping and train_rand."""
    m = Path(root) / "object" / "devkit" / "mapping"
    lines = [ln.split() for ln in (m / "train_mapping.txt").read_text().splitlines() if ln.strip()]
    rand = [int(x) for x in (m / "train_rand.txt").read_text().strip().split(",") if x.strip()]
    out = []
    for i, r in enumerate(rand):
        if not 1 <= r <= len(lines):
            raise ValueError(f"{m / 'train_rand.txt'}: entry {i} = {r} outside 1..{len(lines)}")
        _, drive, frame = lines[r - 1]
        out.append((drive, int(frame)))
    return out


def keyframe_window(root: str | Path, object_index: int, size: int = 21) -> Window:
    """The window of ``size`` adjacent raw frames around object frame ``object_index``.

    (size - 1) // 2 frames before and size // 2 after the keyframe, shifted to stay inside the
    sequence; ``Window.keyframe`` is the keyframe's position in the window.
    """
    seq, t = object_mapping(root)[object_index]
    gt = load_truth(root, seq)
    n = gt.frames
    size = min(size, n)
    start = max(0, min(t - (size - 1) // 2, n - size))
    frames, _ = load_synthetic_sequence(root, seq, list(range(start, start + size)))
    return Window(sequence=seq, frames=frames, keyframe=t - start)


_DIGITS = re.compile(r"(\d+)(?:_sync)?$")


def resolve_key(root: str | Path, key: tuple[str, int]) -> tuple[str, int]:
    """(sequence, frame) of a frame key: raw keys as they are, object-layout keys via the mapping."""
    seq, idx = str(key[0]), int(key[1])
    root = Path(root)
    if (root / "sequences" / seq).is_dir():
        return seq, idx
    if seq in ("object", "training", "image_2", "kitti-object"):
        return object_mapping(root)[idx]
    m = _DIGITS.search(seq)
    if m:
        for name in (m.group(1), m.group(1)[-4:].zfill(4)):
            if (root / "sequences" / name).is_dir():
                return name, idx
    raise KeyError(f"{root}: frame key {key!r} names no synthetic sequence (have {list_sequences(root)})")
