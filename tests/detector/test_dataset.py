"""The KITTI data set: real frames, targets, flip consistency, scale augmentation, label sources."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from plot_train.data.kitti.calib import read_calib_file
from plot_train.data.kitti.flip import flip_object, flip_P2
from plot_train.data.kitti.labels import read_label_file
from plot_train.data.kitti.objects import KittiObject
from plot_train.train.augment import affine_matrix
from plot_train.train.config import AugmentConfig
from plot_train.train.kitti_dataset import KittiDetectionDataset, collate

from .conftest import _corners, project

CLASSES = ("Car", "Pedestrian", "Cyclist")


def _projected_box(P2, obj):
    uv = project(P2, _corners(obj.location, obj.dims, obj.ry))
    return np.r_[uv.min(0), uv.max(0)]


@pytest.mark.realdata
def test_real_frames_give_targets(real_kitti):
    ds = KittiDetectionDataset(root=real_kitti, split="all", resolution=(1280, 384), classes=CLASSES)
    assert len(ds) == 30
    n = 0
    for i in range(len(ds)):
        s = ds[i]
        assert s.image.shape == (3, 384, 1280) and torch.isfinite(s.image).all()
        t = s.targets
        n += len(t)
        assert (t.boxes[:, :2] >= 0).all() and (t.boxes[:, :2] < 1).all() and (t.boxes[:, 2:] >= 0).all()
        assert ((t.depth >= 2) & (t.depth <= 65)).all()
    assert n >= 20  # the 30 frames hold dozens of usable cars / pedestrians
    b = collate([ds[0], ds[2]])
    assert b.images.shape == (2, 3, 384, 1280) and b.P2.shape == (2, 3, 4)


@pytest.mark.realdata
def test_flip_is_consistent_with_its_labels(real_kitti):
    """Project the flipped 3D box with the flipped P2: it must land on the flipped 2D box."""
    checked = 0
    for fid in ("000000", "000003", "000007"):
        P2 = read_calib_file(real_kitti / "calib" / f"{fid}.txt").P2
        W = 1242
        P2f = flip_P2(P2, W)
        for o in read_label_file(real_kitti / "label_2" / f"{fid}.txt"):
            if o.type == "DontCare" or o.location[2] < 2:
                continue
            box = _projected_box(P2, o)
            probe = KittiObject(type=o.type, bbox=box, dims=o.dims, location=o.location, ry=o.ry, alpha=o.alpha)
            f = flip_object(probe, W)
            np.testing.assert_allclose(_projected_box(P2f, f), f.bbox, atol=1e-6)
            # alpha stays the KITTI observation angle of the flipped box
            a = (f.ry - np.arctan2(f.location[0], f.location[2]) + np.pi) % (2 * np.pi) - np.pi
            assert abs((a - f.alpha + np.pi) % (2 * np.pi) - np.pi) < 0.02
            checked += 1
    assert checked >= 3


@pytest.mark.realdata
def test_flipped_sample_targets_mirror(real_kitti):
    plain = KittiDetectionDataset(root=real_kitti, split=["000000"], resolution=(1280, 384), classes=CLASSES)
    flip = KittiDetectionDataset(root=real_kitti, split=["000000"], resolution=(1280, 384), classes=CLASSES,
                                 augment=AugmentConfig(photometric=False, flip_prob=1.0, crop_prob=0.0))
    a, b = plain[0], flip[0]
    assert len(a.targets) == len(b.targets) == 1
    # the image and the projected centre are mirrored about the network image's centre line
    np.testing.assert_allclose(b.image.numpy(), a.image.numpy()[:, :, ::-1], atol=0.02)
    W = 1280
    assert abs(b.targets.boxes[0, 0] * W - (W - 1 - a.targets.boxes[0, 0] * W)) < 1e-2
    torch.testing.assert_close(b.targets.boxes[0, 2:4], a.targets.boxes[0, [3, 2]], atol=1e-5, rtol=0)
    assert abs(b.targets.depth[0] - a.targets.depth[0]) < 1e-4


@pytest.mark.realdata
def test_scale_augmentation_scales_depth(real_kitti):
    ds = KittiDetectionDataset(root=real_kitti, split=["000000"], resolution=(1280, 384), classes=CLASSES,
                               augment=AugmentConfig(photometric=False, flip_prob=0.0, crop_prob=1.0), seed=5)
    plain = KittiDetectionDataset(root=real_kitti, split=["000000"], resolution=(1280, 384), classes=CLASSES)
    s, p = ds[0], plain[0]
    assert s.draw.crop_scale != 1.0
    torch.testing.assert_close(s.targets.depth, p.targets.depth * s.draw.crop_scale)
    # the 2D box shrinks by the same factor when the crop grows (uniform scale about the crop centre)
    wa = s.targets.boxes2d_px[0, 2] - s.targets.boxes2d_px[0, 0]
    wp = p.targets.boxes2d_px[0, 2] - p.targets.boxes2d_px[0, 0]
    assert abs(wa * s.draw.crop_scale - wp) < 1e-3


def test_affine_maps_crop_centre_to_output_centre():
    A = affine_matrix(np.array([600.0, 180.0]), 1200.0, (400, 128))
    np.testing.assert_allclose(A @ [600, 180, 1], [199.5, 63.5, 1])
    assert A[0, 0] == A[1, 1] == 400 / 1200


def test_label_source_replaces_label_2(synthetic_kitti):
    calls = []

    def source(fid):
        calls.append(fid)
        return [KittiObject(type="Car", bbox=[100, 40, 160, 70], dims=[1.5, 1.6, 3.9], location=[0.5, 1.65, 15.0],
                            ry=0.0, alpha=0.0)]

    ds = KittiDetectionDataset(root=synthetic_kitti, split="all", resolution=(256, 96), classes=("Car",),
                               label_source=source)
    s = ds[1]
    assert calls == ["000001"] and len(s.targets) == 1
    assert abs(s.targets.depth[0].item() - (15.0)) < 1e-4  # the centre's z (no offset in z)


def test_missing_folder_and_split_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="image_2"):
        KittiDetectionDataset(root=tmp_path, split="all", resolution=(256, 96), classes=("Car",))
    (tmp_path / "image_2").mkdir()
    (tmp_path / "calib").mkdir()
    with pytest.raises(FileNotFoundError, match="train.txt"):
        KittiDetectionDataset(root=tmp_path, split="train", resolution=(256, 96), classes=("Car",))
