"""``boxes``: a Segmenter from given 2D detections (KITTI GT-2D, any detector's boxes, MOT det.txt).

What it reads:
    * a folder of per-frame KITTI ``label_2`` files (class, 2D box, optional 16th score column;
      the 3D columns are ignored), matched to frames by stem: ``000123.txt`` or ``0000000123.txt``
      is frame index 123; when the folder has a sub-folder named like the frame's sequence
      (``frame.key[0]``), that sub-folder is used;
    * a MOT ``det.txt`` (frame, id, left, top, width, height, score, ...), class given by the
      caller; MOT frames are 1-based, so frame f is frame index f + ``frame_offset`` (default -1).
    Missing files / frames mean no detections; a malformed line raises FileFormatError naming the
    file and the line. ``DontCare`` boxes are skipped.

Box to mask (per box, with the frame's metric depth; valid depth > 0):
    1. the depth samples inside the box not already claimed by a nearer box go into a histogram of
       log-depth (bins of ``bin_rel`` = 3 % of depth, smoothed with [1 2 1] / 4); bins below
       ``sep_frac`` (15 %) of the highest bin separate the depth modes (1-D clusters). A histogram,
       not a gap rule, because dense depth bridges object and background with a thin chain of
       ground pixels whose depth grows towards the horizon; in the synthetic bench this lifted the
       mean IoU with exact depth from 0.65 (0.5 m / 8 % gap clustering) to 0.91. Known limit: a
       surface seen at a grazing angle (the side of a truck alongside) spreads thinly over many
       depths and only its nearest dense part is kept (``bridge_bins`` > 0 joins modes separated
       by that many thin, non-empty bins: better recall there, lower IoU on the synthetic bench);
    2. the object's mode is the *nearest* cluster holding at least ``min_mode_frac`` (20 %) of the
       samples (the occluders in front of an object are claimed by their own, nearer boxes first);
    3. every box pixel takes the label (in mode / not) of its nearest depth sample, so sparse
       LiDAR depth gives a filled mask (dense depth: each pixel is its own sample);
    4. with fewer than ``min_samples`` samples, or a mode mask under ``min_mask_frac`` of the box,
       the mask falls back to the box eroded by ``erode_frac`` of its width / height on each side.
    ``Instances.source`` says which: ``"depth_mode"`` or ``"eroded_box"`` (PLOT writes it into the
    label sidecar). Boxes are processed nearest first (lowest bottom edge first, the ground-plane
    guess); pixels two masks share go to the one with the smaller median mode depth (fallback masks
    count as infinitely far), so the nearer object wins them.

Because a Segmenter receives only (frame, prompts), the segmenter is built with a DepthEstimator
(for example the ``lidar`` backend, or a monocular model) and caches its depth per frame key.
Prompts filter classes case-insensitively ("car" keeps "Car"; "person" keeps "Pedestrian"); no
prompts keep every class.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from plot_train.data.frames import Frame
from plot_train.data.loaders._io import FileFormatError, require_file
from plot_train.perception.protocols import DepthEstimator, Instances
from plot_train.perception.registry import SEGMENTERS, BuildContext, construct

PROMPT_ALIASES = {"person": "pedestrian", "people": "pedestrian", "bicycle": "cyclist", "vehicle": "car"}


@dataclass
class Detection2D:
    """One given 2D detection: class name, box (left, top, right, bottom) pixels, score in [0, 1]."""

    cls: str
    box: np.ndarray
    score: float = 1.0


class BoxSource(Protocol):
    """Where the detections of a frame come from."""

    def detections(self, key: tuple[str, int]) -> list[Detection2D]: ...


def read_kitti_boxes(path: str | os.PathLike) -> list[Detection2D]:
    """Detections of one KITTI ``label_2`` file (15 columns, or 16 with a score; 3D ignored).

    Ground truth without a score column gets score 1.0. DontCare lines are skipped.
    """
    path = require_file(path, "KITTI label file")
    out = []
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) not in (15, 16):
            raise FileFormatError(path, f"line {n}", f"expected 15 or 16 columns, found {len(parts)}")
        try:
            box = np.array([float(v) for v in parts[4:8]])
            score = float(parts[15]) if len(parts) == 16 else 1.0
        except ValueError as exc:
            raise FileFormatError(path, f"line {n}", f"bad box or score ({exc})") from None
        if not (np.all(np.isfinite(box)) and box[2] >= box[0] and box[3] >= box[1]):
            raise FileFormatError(path, f"line {n}", f"box is not left <= right, top <= bottom: {box.tolist()}")
        if parts[0] == "DontCare":
            continue
        out.append(Detection2D(parts[0], box, score))
    return out


def read_mot_detections(path: str | os.PathLike, cls: str, frame_offset: int = -1) -> dict[int, list[Detection2D]]:
    """{frame index: detections} of a MOT ``det.txt`` (comma separated; frame f -> f + frame_offset).

    Columns: frame, id, left, top, width, height, score[, x, y, z]. Errors name the file and line.
    """
    path = require_file(path, "MOT det.txt")
    out: dict[int, list[Detection2D]] = {}
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        parts = [p.strip() for p in line.replace(";", ",").split(",")]
        if len(parts) < 7:
            raise FileFormatError(path, f"line {n}", f"expected at least 7 comma-separated columns, found {len(parts)}")
        try:
            frame = int(float(parts[0]))
            left, top, width, height, score = (float(v) for v in parts[2:7])
        except ValueError as exc:
            raise FileFormatError(path, f"line {n}", f"not a number ({exc})") from None
        if width < 0 or height < 0:
            raise FileFormatError(path, f"line {n}", f"negative box size {width} x {height}")
        out.setdefault(frame + frame_offset, []).append(
            Detection2D(cls, np.array([left, top, left + width, top + height]), float(np.clip(score, 0.0, 1.0)))
        )
    return out


class KittiBoxFolder:
    """BoxSource over a folder of per-frame KITTI label files (see module docstring for matching)."""

    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise FileNotFoundError(f"boxes folder not found: {self.folder}")
        self._index: dict[Path, dict[int, Path]] = {}

    def _files(self, folder: Path) -> dict[int, Path]:
        if folder not in self._index:
            self._index[folder] = {int(p.stem): p for p in folder.glob("*.txt") if p.stem.isdigit()}
        return self._index[folder]

    def detections(self, key: tuple[str, int]) -> list[Detection2D]:
        sub = self.folder / str(key[0])
        folder = sub if sub.is_dir() else self.folder
        path = self._files(folder).get(int(key[1]))
        return [] if path is None else read_kitti_boxes(path)


class MotDetections:
    """BoxSource over one MOT ``det.txt`` (one sequence; ``frame.key[0]`` is not used)."""

    def __init__(self, path: str | os.PathLike, cls: str = "Car", frame_offset: int = -1, min_score: float = 0.0):
        self.path = Path(path)
        self._by_frame = read_mot_detections(path, cls, frame_offset)
        self.min_score = float(min_score)

    def detections(self, key: tuple[str, int]) -> list[Detection2D]:
        return [d for d in self._by_frame.get(int(key[1]), []) if d.score >= self.min_score]


@dataclass(frozen=True)
class BoxMaskConfig:
    """Settings of the box -> mask refinement (module docstring; chosen on the synthetic bench,
    docs/bench/loaders.md)."""

    bin_rel: float = 0.03
    sep_frac: float = 0.15
    bridge_bins: int = 0
    min_mode_frac: float = 0.2
    min_samples: int = 10
    min_mask_frac: float = 0.1
    erode_frac: float = 0.1


def depth_clusters(z: np.ndarray, bin_rel: float = 0.03, sep_frac: float = 0.15,
                   bridge_bins: int = 0) -> list[np.ndarray]:
    """Depth modes of samples ``z`` (metres, > 0): index arrays into z, nearest mode first.

    Histogram of log z with bins ``bin_rel`` wide, smoothed [1 2 1] / 4; runs of bins holding at
    least ``sep_frac`` of the highest smoothed bin are the modes; two modes separated by at most
    ``bridge_bins`` thin bins that all hold samples are one mode (a surface seen at a grazing
    angle, such as the side of a truck alongside, spreads thinly over many depths); samples in
    the remaining thin bins belong to no mode.
    """
    if z.size == 0:
        return []
    lz = np.log(z.astype(np.float64))
    idx = ((lz - lz.min()) / bin_rel).astype(np.int64)
    n = int(idx.max()) + 1
    counts = np.bincount(idx, minlength=n).astype(np.float64)
    smooth = np.convolve(np.r_[0.0, counts, 0.0], [0.25, 0.5, 0.25], mode="same")[1:-1]
    dense = smooth >= sep_frac * smooth.max()
    edges = np.diff(np.r_[0, dense.astype(np.int8), 0])
    runs = [[a, b] for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))]
    merged = [runs[0]]
    for a, b in runs[1:]:
        gap = counts[merged[-1][1]:a]
        if len(gap) <= bridge_bins and (gap > 0).all():
            merged[-1][1] = b
        else:
            merged.append([a, b])
    return [np.flatnonzero((idx >= a) & (idx < b)) for a, b in merged]


def _box_pixels(box: np.ndarray, width: int, height: int) -> tuple[int, int, int, int]:
    """Integer pixel range [x0, x1) x [y0, y1) of pixel centres inside the box, clipped."""
    x0 = int(np.clip(np.ceil(box[0] - 0.5), 0, width))
    y0 = int(np.clip(np.ceil(box[1] - 0.5), 0, height))
    x1 = int(np.clip(np.floor(box[2] + 0.5), 0, width))
    y1 = int(np.clip(np.floor(box[3] + 0.5), 0, height))
    return x0, y0, max(x0, x1), max(y0, y1)


def box_mask(box: np.ndarray, width: int, height: int) -> np.ndarray:
    """The raw (H, W) bool mask of a box (pixel centres inside it)."""
    m = np.zeros((height, width), bool)
    x0, y0, x1, y1 = _box_pixels(box, width, height)
    m[y0:y1, x0:x1] = True
    return m


def eroded_box_mask(box: np.ndarray, width: int, height: int, frac: float) -> np.ndarray:
    """The box shrunk by ``frac`` of its width / height on each side, as an (H, W) bool mask."""
    bw, bh = box[2] - box[0], box[3] - box[1]
    shrunk = np.array([box[0] + frac * bw, box[1] + frac * bh, box[2] - frac * bw, box[3] - frac * bh])
    return box_mask(shrunk, width, height)


def refine_boxes(boxes: np.ndarray, depth: np.ndarray | None, config: BoxMaskConfig = BoxMaskConfig()
                 ) -> tuple[np.ndarray, list[str], np.ndarray]:
    """Masks for (N, 4) boxes from an (H, W) depth map (module docstring, steps 1-4).

    Returns (masks (N, H, W) bool, source per box, mode depth (N,) metres, inf for fallbacks).
    ``depth`` None means no depth at all (every box falls back). Shape of the output follows
    ``depth`` (or must be given through a depth of zeros).
    """
    from scipy.ndimage import distance_transform_edt

    if depth is None:
        raise ValueError("refine_boxes needs a depth map (pass zeros for 'no depth')")
    height, width = depth.shape
    n = len(boxes)
    masks = np.zeros((n, height, width), bool)
    sources = ["eroded_box"] * n
    mode_depth = np.full(n, np.inf)
    claimed = np.zeros((height, width), bool)
    valid_all = np.isfinite(depth) & (depth > 0)
    order = np.argsort(-np.asarray(boxes)[:, 3], kind="stable") if n else []
    for i in order:
        box = np.asarray(boxes[i], np.float64)
        x0, y0, x1, y1 = _box_pixels(box, width, height)
        area = (x1 - x0) * (y1 - y0)
        done = False
        if area > 0:
            crop = depth[y0:y1, x0:x1]
            valid = valid_all[y0:y1, x0:x1]
            free = valid & ~claimed[y0:y1, x0:x1]
            zs = crop[free]
            if zs.size >= config.min_samples:
                clusters = depth_clusters(zs, config.bin_rel, config.sep_frac, config.bridge_bins)
                need = config.min_mode_frac * zs.size
                mode = next((c for c in clusters if c.size >= need), max(clusters, key=len))
                lo, hi = zs[mode].min(), zs[mode].max()
                inmode = free & (crop >= lo) & (crop <= hi)
                # Every pixel takes the label of its nearest depth sample (claimed samples count as "not").
                _, (iy, ix) = distance_transform_edt(~valid, return_indices=True)
                m = inmode[iy, ix]
                if m.sum() >= config.min_mask_frac * area:
                    masks[i, y0:y1, x0:x1] = m
                    sources[i] = "depth_mode"
                    mode_depth[i] = float(np.median(zs[mode]))
                    done = True
        if not done:
            masks[i] = eroded_box_mask(box, width, height, config.erode_frac)
        claimed |= masks[i]
    # Shared pixels go to the nearer object (smaller mode depth); ties keep the first processed.
    if n > 1:
        count = masks.sum(axis=0)
        if (count > 1).any():
            rank = np.argsort(mode_depth, kind="stable")
            owner = np.full((height, width), -1)
            for i in rank[::-1]:
                owner[masks[i]] = i
            shared = count > 1
            for i in range(n):
                masks[i] &= ~shared | (owner == i)
    return masks, sources, mode_depth


def _wanted(cls: str, prompts: Sequence[str] | None) -> bool:
    if not prompts:
        return True
    names = {PROMPT_ALIASES.get(p.strip().lower().rstrip("."), p.strip().lower().rstrip(".")) for p in prompts}
    c = cls.lower()
    return c in names or PROMPT_ALIASES.get(c, c) in names


@SEGMENTERS.register
class BoxSegmenter:
    """Segmenter that turns given 2D boxes into instance masks refined by the frame's depth.

    ``boxes``: a BoxSource (KittiBoxFolder, MotDetections); ``depth``: a DepthEstimator whose depth
    of each frame is cached by ``frame.key`` (``cache_size`` frames); ``depth=None`` uses the eroded
    boxes only. Registry key ``boxes``.
    """

    name = "boxes"
    help = "given 2D boxes (KITTI label_2 folder or MOT det.txt) turned into masks with the frame's depth"
    weights = ()
    needs = ("boxes",)

    def __init__(self, *, boxes: BoxSource, depth: DepthEstimator | None, config: BoxMaskConfig | None = None,
                 min_score: float = 0.0, cache_size: int = 64):
        self.boxes = boxes
        self.depth = depth
        self.config = config or BoxMaskConfig()
        self.min_score = float(min_score)
        self.cache_size = int(cache_size)
        self._depth_cache: OrderedDict[tuple, np.ndarray] = OrderedDict()

    @classmethod
    def build(cls, options: dict, context: BuildContext) -> BoxSegmenter:
        """Options: ``boxes=PATH`` (a folder of KITTI label_2-style files, or a MOT det.txt with
        ``cls``, ``frame_offset``), ``min_score``, ``cache_size`` and the BoxMaskConfig fields
        (bin_rel, sep_frac, bridge_bins, min_mode_frac, min_samples, min_mask_frac, erode_frac).
        The masks are refined with ``context.depth``."""
        opts = dict(options)
        path = opts.pop("boxes", None) or opts.pop("path", None)
        if path is None:
            raise ValueError("segmenter 'boxes' needs the option boxes=PATH (a folder of KITTI label_2-style "
                             "files, one per frame, or a MOT det.txt)")
        path = Path(path).expanduser()
        mot = {k: opts.pop(k) for k in ("cls", "frame_offset") if k in opts}
        if path.is_file():
            source: BoxSource = MotDetections(path, **mot)
        elif path.is_dir():
            if mot:
                raise ValueError(f"segmenter 'boxes': options {sorted(mot)} apply to a MOT det.txt, not a folder")
            source = KittiBoxFolder(path)
        else:
            raise FileNotFoundError(f"segmenter 'boxes': boxes path not found: {path}")
        fields = set(BoxMaskConfig.__dataclass_fields__)
        mask_opts = {k: opts.pop(k) for k in list(opts) if k in fields}
        config = BoxMaskConfig(**mask_opts) if mask_opts else None
        return construct(cls, {"boxes": source, "depth": context.depth, "config": config, **opts}, cls.name)

    def identity(self) -> dict:
        from dataclasses import asdict

        dep = None
        if self.depth is not None:
            fn = getattr(self.depth, "identity", None)
            dep = fn() if callable(fn) else self.depth.name
        src = getattr(self.boxes, "folder", None) or getattr(self.boxes, "path", None)
        return {"name": self.name, "boxes": str(src), "depth": dep, "min_score": self.min_score,
                **asdict(self.config)}

    def frame_depth(self, frame: Frame) -> np.ndarray:
        """The (H, W) depth of ``frame`` (zeros without a depth backend), cached per key."""
        key = (frame.key, frame.image.shape)
        if key in self._depth_cache:
            self._depth_cache.move_to_end(key)
            return self._depth_cache[key]
        if self.depth is None:
            d = np.zeros((frame.height, frame.width), np.float32)
        else:
            d = np.asarray(self.depth.estimate(frame).depth, np.float32)
        self._depth_cache[key] = d
        while len(self._depth_cache) > self.cache_size:
            self._depth_cache.popitem(last=False)
        return d

    def segment(self, frame: Frame, prompts: Sequence[str]) -> Instances:
        """Instances of the frame's given boxes of the prompted classes (module docstring)."""
        dets = [d for d in self.boxes.detections(frame.key) if d.score >= self.min_score and _wanted(d.cls, prompts)]
        if not dets:
            return Instances.empty(frame.height, frame.width)
        boxes = np.stack([d.box for d in dets])
        masks, sources, _ = refine_boxes(boxes, self.frame_depth(frame), self.config)
        return Instances(masks=masks, classes=[d.cls for d in dets],
                         scores=np.array([d.score for d in dets], np.float32), boxes=boxes.astype(np.float32),
                         source=sources)
