"""A KITTI object-layout data set for the detector, with a pluggable label source.

Layout: ``root/image_2/<id>.png``, ``root/calib/<id>.txt``, ``root/label_2/<id>.txt``, split files
``root/ImageSets/<split>.txt`` or ``root/../ImageSets/<split>.txt`` (one id per line). Split
``all`` means every image when no such file exists.

``label_source(frame_id) -> list[KittiObject]`` replaces ``label_2`` (pseudo-labels from PLOT,
``--pseudo DIR``...); None reads ``label_2``.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from monodetr import EncodedBoxes, HeadingCoder

from plot_train.data.kitti.calib import read_calib_file
from plot_train.data.kitti.flip import flip_object, flip_P2
from plot_train.data.kitti.labels import read_label_file
from plot_train.data.kitti.objects import KittiObject
from plot_train.data.kitti.splits import read_split
from plot_train.train.augment import (
    AugmentDraw,
    affine_matrix,
    draw_augmentation,
    photometric_distort,
    warp_image,
)
from plot_train.train.config import AugmentConfig, FilterConfig
from plot_train.train.targets import encode_objects

LabelSource = Callable[[str], list[KittiObject]]

# ImageNet statistics (torchvision backbones; MonoDETR kitti_dataset.py uses the same).
MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)


@dataclass
class Sample:
    """One network input. image (3, H, W) float32 normalised; P2 (3, 4) of the network image
    (un-augmented resize, flip applied); targets in the network frame; net_to_image (3, 3)
    maps network pixels to original-image pixels (un-augmented); image_size (W, H) original."""

    frame_id: str
    image: torch.Tensor
    P2: torch.Tensor
    targets: EncodedBoxes
    net_to_image: np.ndarray
    image_size: tuple[int, int]
    draw: AugmentDraw


@dataclass
class Batch:
    """Collated samples: images (B, 3, H, W), P2 (B, 3, 4), per-image lists for the rest."""

    frame_ids: list[str]
    images: torch.Tensor
    P2: torch.Tensor
    targets: list[EncodedBoxes]
    net_to_image: list[np.ndarray]
    image_sizes: list[tuple[int, int]]

    def __len__(self) -> int:
        return len(self.frame_ids)


def collate(samples: list[Sample]) -> Batch:
    return Batch(frame_ids=[s.frame_id for s in samples], images=torch.stack([s.image for s in samples]),
                 P2=torch.stack([s.P2 for s in samples]), targets=[s.targets for s in samples],
                 net_to_image=[s.net_to_image for s in samples], image_sizes=[s.image_size for s in samples])


def label_dir_source(label_dir: str | Path) -> LabelSource:
    """A label source reading ``<label_dir>/<frame_id>.txt``; a missing file means no objects."""
    label_dir = Path(label_dir)
    if not label_dir.is_dir():
        raise FileNotFoundError(f"label folder not found: {label_dir}")

    def source(frame_id: str) -> list[KittiObject]:
        p = label_dir / f"{frame_id}.txt"
        return read_label_file(p) if p.is_file() else []

    return source


class KittiDetectionDataset(torch.utils.data.Dataset):
    """KITTI frames -> :class:`Sample` (see the module docstring).

    augment: None (evaluation: just the resize) or an :class:`AugmentConfig` (training).
    Every random draw comes from ``numpy.random.default_rng((seed, epoch, index))``; call
    :meth:`set_epoch` each epoch for fresh draws.
    """

    def __init__(self, *, root: str | Path, split: str | list[str], resolution: tuple[int, int],
                 classes: tuple[str, ...], filters: FilterConfig | None = None, augment: AugmentConfig | None = None,
                 label_source: LabelSource | None = None, num_heading_bins: int = 12, seed: int = 0) -> None:
        self.root = Path(root)
        for sub in ("image_2", "calib"):
            if not (self.root / sub).is_dir():
                raise FileNotFoundError(f"{self.root}: missing {sub}/ (expected the KITTI object layout)")
        self.ids = list(split) if isinstance(split, (list, tuple)) else read_split(self.root, split)
        self.resolution = tuple(int(v) for v in resolution)
        self.classes = tuple(classes)
        self.filters = filters or FilterConfig()
        self.augment = augment if (augment is not None and augment.enabled) else None
        self.label_source = label_source or label_dir_source(self.root / "label_2")
        self.heading = HeadingCoder(num_bins=num_heading_bins)
        self.seed = int(seed)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.ids)

    def image_path(self, frame_id: str) -> Path:
        return self.root / "image_2" / f"{frame_id}.png"

    def load_image(self, frame_id: str) -> np.ndarray:
        p = self.image_path(frame_id)
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if img is None:
            raise FileNotFoundError(f"cannot read image {p}")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    def load_P2(self, frame_id: str) -> np.ndarray:
        return read_calib_file(self.root / "calib" / f"{frame_id}.txt").P2

    def objects(self, frame_id: str) -> list[KittiObject]:
        """The frame's labels from the label source, as read (no filter, DontCare included)."""
        return self.label_source(frame_id)

    def base_affine(self, image_size: tuple[int, int]) -> np.ndarray:
        """Original -> network pixels without augmentation (uniform scale by width, centred)."""
        W, H = image_size
        return affine_matrix(np.array([(W - 1) / 2, (H - 1) / 2]), W, self.resolution)

    def __getitem__(self, index: int) -> Sample:
        frame_id = self.ids[index]
        image = self.load_image(frame_id)
        P2 = self.load_P2(frame_id)
        H0, W0 = image.shape[:2]
        objects = self.objects(frame_id)
        draw = AugmentDraw()
        if self.augment is not None:
            a = self.augment
            # crc32, not hash(): stable across processes (DataLoader workers, reruns).
            rng = np.random.default_rng((self.seed, self.epoch, index, zlib.crc32(frame_id.encode())))
            draw = draw_augmentation(rng, (W0, H0), photometric=a.photometric, flip_prob=a.flip_prob,
                                     crop_prob=a.crop_prob, scale=a.scale, shift=a.shift)
            if draw.photometric:
                image = photometric_distort(image, rng)
            if draw.flip:
                image = np.ascontiguousarray(image[:, ::-1])
                P2 = flip_P2(P2, W0)
                objects = [flip_object(o, W0) for o in objects]
        A_base = self.base_affine((W0, H0))
        center = np.array([(W0 - 1) / 2 + draw.shift[0], (H0 - 1) / 2 + draw.shift[1]])
        A = affine_matrix(center, W0 * draw.crop_scale, self.resolution)
        net = warp_image(image, A, self.resolution)
        x = (net.astype(np.float32) / 255.0 - MEAN) / STD
        targets = encode_objects(objects, classes=self.classes, P2_src=P2, A=A, image_wh=self.resolution,
                                 crop_scale=draw.crop_scale, filters=self.filters, heading=self.heading)
        return Sample(frame_id=frame_id, image=torch.from_numpy(x.transpose(2, 0, 1).copy()),
                      P2=torch.as_tensor(A_base @ P2, dtype=torch.float32), targets=targets,
                      net_to_image=np.linalg.inv(A_base), image_size=(W0, H0), draw=draw)
