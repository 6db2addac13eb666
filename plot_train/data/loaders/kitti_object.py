"""KITTI object: the plain layout and keyframe windows of adjacent raw frames.

Plain layout (KITTI object devkit)::

    ROOT/training/image_2/NNNNNN.png, calib/NNNNNN.txt, label_2/NNNNNN.txt
    ROOT/ImageSets/{train,val,trainval,test}.txt   (one 6-digit index per line; also accepted
                                                     in ROOT/training/ImageSets)

Adjacent frames (KITTI object devkit ``mapping/``): ``train_rand.txt`` is one comma-separated
line, a 1-based permutation: object training frame i is line ``rand[i]`` (1-based) of
``train_mapping.txt``, which reads ``DATE DRIVE FRAME`` (e.g. ``2011_09_26
2011_09_26_drive_0005_sync 0000000109``). Keyframe windows gather ``size`` frames of that raw
drive around that frame from a KITTI raw tree (``RAW/DATE/DRIVE/image_02/data``), clamped at the
drive's ends by shifting the window (see :mod:`plot_train.data.loaders.windows`). Those frames use
the raw day's calibration; their keys are (DRIVE, raw frame index).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from plot_train.data.frames import Frame, Window
from plot_train.data.loaders._io import (
    IMAGE_SUFFIXES,
    FileFormatError,
    read_image_rgb,
    require_dir,
    require_file,
)
from plot_train.data.loaders.calib import CameraCalib, read_object_calib
from plot_train.data.loaders.kitti_raw import load_kitti_raw_drive
from plot_train.data.loaders.source import FrameSequence
from plot_train.data.loaders.windows import keyframe_window


@dataclass(frozen=True)
class RawFrameRef:
    """Where an object frame comes from in KITTI raw: day folder, drive folder, frame index."""

    date: str
    drive: str
    frame: int


def read_devkit_mapping(mapping_path: str | os.PathLike, rand_path: str | os.PathLike) -> list[RawFrameRef]:
    """Object training frame i -> RawFrameRef, from ``train_mapping.txt`` and ``train_rand.txt``.

    Errors name the file and the line / entry that is malformed or out of range.
    """
    mapping_path = require_file(mapping_path, "KITTI devkit train_mapping.txt")
    rand_path = require_file(rand_path, "KITTI devkit train_rand.txt")
    rows: list[RawFrameRef] = []
    for n, line in enumerate(mapping_path.read_text().splitlines(), start=1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 3 or not parts[2].isdigit():
            raise FileFormatError(mapping_path, f"line {n}", f"expected 'DATE DRIVE FRAME', got {line!r}")
        rows.append(RawFrameRef(parts[0], parts[1], int(parts[2])))
    out = []
    tokens = [t for t in rand_path.read_text().replace("\n", ",").split(",") if t.strip()]
    for i, tok in enumerate(tokens):
        try:
            j = int(tok)
        except ValueError:
            raise FileFormatError(rand_path, f"entry {i + 1}", f"not an integer: {tok.strip()!r}") from None
        if not 1 <= j <= len(rows):
            raise FileFormatError(rand_path, f"entry {i + 1}", f"index {j} outside 1..{len(rows)} of {mapping_path.name}")
        out.append(rows[j - 1])
    return out


class KittiObjectSet:
    """The plain KITTI object layout of one split (``training`` or ``testing``)."""

    def __init__(self, root: str | os.PathLike, split: str = "training", camera: int = 2):
        root = Path(root)
        self.root = root
        self.split_dir = require_dir(root / split if (root / split).is_dir() else root, "KITTI object split folder")
        self.split = split
        self.camera = camera
        self.image_dir = require_dir(self.split_dir / f"image_{camera}", "KITTI object image folder")
        self.indices = sorted(int(p.stem) for p in self.image_dir.iterdir()
                              if p.suffix.lower() in IMAGE_SUFFIXES and p.stem.isdigit())
        if not self.indices:
            raise FileNotFoundError(f"no numbered images in {self.image_dir}")

    def image_set(self, name: str) -> list[int]:
        """Indices listed in ``ImageSets/<name>.txt`` (ROOT/ImageSets or the split's ImageSets)."""
        for folder in (self.root / "ImageSets", self.split_dir / "ImageSets", self.root.parent / "ImageSets"):
            path = folder / f"{name}.txt"
            if path.is_file():
                out = []
                for n, line in enumerate(path.read_text().splitlines(), start=1):
                    if line.strip():
                        if not line.strip().isdigit():
                            raise FileFormatError(path, f"line {n}", f"not a frame index: {line.strip()!r}")
                        out.append(int(line))
                return out
        raise FileNotFoundError(f"ImageSets/{name}.txt not found under {self.root} or {self.split_dir}")

    def image_path(self, index: int) -> Path:
        return self.image_dir / f"{index:06d}.png"

    def calib_path(self, index: int) -> Path:
        return self.split_dir / "calib" / f"{index:06d}.txt"

    def label_path(self, index: int) -> Path:
        """``label_2/NNNNNN.txt`` (read with plot_train.data.kitti.labels.read_label_file)."""
        return self.split_dir / f"label_{self.camera}" / f"{index:06d}.txt"

    def calib(self, index: int) -> CameraCalib:
        return read_object_calib(self.calib_path(index), camera=self.camera)

    def frame(self, index: int) -> Frame:
        """Object frame ``index`` with key (split, index); timestamp 0 (object frames are single)."""
        calib = self.calib(index)
        return Frame(image=read_image_rgb(self.image_path(index)), K=calib.K, key=(self.split, index),
                     p2_offset=calib.p2_offset)

    def window(self, index: int) -> Window:
        """A one-frame Window (keyframe 0) for labeling without adjacent frames."""
        return Window(sequence=self.split, frames=[self.frame(index)], keyframe=0)


class KittiObjectAdjacent:
    """Keyframe-centred windows of raw frames for KITTI object training frames (module docstring).

    ``raw_root`` holds DATE folders with the day calibration and the drives. Drives are indexed
    on first use and kept. ``size`` frames per window (clamped at drive ends).
    """

    def __init__(self, *, raw_root: str | os.PathLike, mapping_path: str | os.PathLike,
                 rand_path: str | os.PathLike, size: int = 20, camera: int = 2):
        self.raw_root = require_dir(raw_root, "KITTI raw root")
        self.mapping = read_devkit_mapping(mapping_path, rand_path)
        self.size = int(size)
        self.camera = camera
        self._drives: dict[tuple[str, str], FrameSequence] = {}

    @classmethod
    def from_mapping_dir(cls, *, raw_root: str | os.PathLike, mapping_dir: str | os.PathLike, **kwargs):
        """Build from a devkit ``mapping/`` folder holding train_mapping.txt and train_rand.txt."""
        mapping_dir = Path(mapping_dir)
        return cls(raw_root=raw_root, mapping_path=mapping_dir / "train_mapping.txt",
                   rand_path=mapping_dir / "train_rand.txt", **kwargs)

    def raw_ref(self, index: int) -> RawFrameRef:
        if not 0 <= index < len(self.mapping):
            raise IndexError(f"object frame {index} outside 0..{len(self.mapping) - 1} of the devkit mapping")
        return self.mapping[index]

    def drive(self, ref: RawFrameRef) -> FrameSequence:
        """The raw drive of ``ref``: RAW/DATE/DRIVE, or RAW/DRIVE when there is no DATE folder (the
        synthetic world's ``sequences/NNNN`` with mapping date ``synthetic``)."""
        key = (ref.date, ref.drive)
        if key not in self._drives:
            folder = self.raw_root / ref.date / ref.drive
            if not folder.is_dir() and (self.raw_root / ref.drive).is_dir():
                folder = self.raw_root / ref.drive
            self._drives[key] = load_kitti_raw_drive(folder, calib_dir=folder.parent, camera=self.camera)
        return self._drives[key]

    def window(self, index: int) -> Window:
        """The raw window around object frame ``index``; ``Window.keyframe`` is that frame."""
        ref = self.raw_ref(index)
        seq = self.drive(ref)
        try:
            pos = seq.position_of(ref.frame)
        except KeyError:
            raise FileNotFoundError(f"raw frame {ref.frame:010d} of object frame {index:06d} not in drive "
                                    f"{seq.meta.get('drive_dir')}") from None
        return keyframe_window(seq, pos, self.size)

    def windows(self, indices: list[int]) -> Iterator[tuple[int, Window]]:
        """(object index, window) for each of ``indices``, decoded one window at a time."""
        for i in indices:
            yield i, self.window(i)
