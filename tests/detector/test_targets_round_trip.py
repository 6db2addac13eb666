"""Dataset targets -> 'perfect' detections -> KITTI objects gives back the original labels (real frames)."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch
import torchvision
from monodetr import Detections, config_from_dict, decode_boxes
from monodetr.backbone import Backbone

from plot_train.train.kitti_dataset import KittiDetectionDataset
from plot_train.train.targets import detections_to_objects, kitti_level_ok


@pytest.mark.realdata
def test_targets_decode_back_to_the_labels(real_kitti):
    ds = KittiDetectionDataset(root=real_kitti, split="all", resolution=(1280, 384), classes=("Car", "Pedestrian", "Cyclist"))
    checked = 0
    for i in range(0, 30, 3):
        s = ds[i]
        t = s.targets
        if len(t) == 0:
            continue
        alpha = ds.heading.decode(t.heading_bin, t.heading_res)
        geo = decode_boxes(boxes=t.boxes.double(), depth=t.depth.double(), dims=t.dims.double(), alpha=alpha.double(),
                           P2=s.P2.double(), image_size=(384, 1280))
        det = Detections(labels=t.labels, scores=torch.ones(len(t)), class_scores=torch.ones(len(t)),
                         boxes2d=geo["boxes2d_px"], center_uv=geo["center_uv"], depth=t.depth, dims=t.dims, alpha=alpha,
                         ry=geo["ry"], location=geo["location"])
        objs = detections_to_objects(det, classes=ds.classes, net_to_image=s.net_to_image, image_wh=s.image_size)
        gts = [o for o in ds.objects(s.frame_id) if o.type in ds.classes and kitti_level_ok(o, ds.filters)
               and 2 <= o.location[2] <= 65]
        for o in objs:  # every decoded object is one of the labels, to float32 precision
            d = [np.abs(o.location - g.location).max() for g in gts]
            g = gts[int(np.argmin(d))]
            assert min(d) < 2e-3 and o.type == g.type
            assert abs((o.ry - g.ry + np.pi) % (2 * np.pi) - np.pi) < 1e-4
            np.testing.assert_allclose(o.bbox, np.clip(g.bbox, 0, [1241, 374, 1241, 374]), atol=0.05)
            np.testing.assert_allclose(o.dims, g.dims, atol=1e-5)
            checked += 1
    assert checked >= 5


def test_backbone_loads_a_local_checkpoint(tmp_path, caplog):
    torch.manual_seed(0)
    ref = torchvision.models.resnet18(weights=None)
    path = tmp_path / "r18.pth"
    torch.save(ref.state_dict(), path)
    with caplog.at_level(logging.INFO, logger="monodetr.backbone"):
        bb = Backbone(name="resnet18", pretrained_path=str(path), norm="frozen_bn", freeze_stem=True)
    assert f"loaded pretrained backbone from {path}" in caplog.text
    torch.testing.assert_close(bb.layer4[1].conv2.weight, ref.layer4[1].conv2.weight)
    assert not any(p.requires_grad for p in bb.stem.parameters())
    with caplog.at_level(logging.INFO, logger="monodetr.backbone"):
        Backbone(name="resnet18", pretrained_path=None, norm="group_norm", freeze_stem=False)
    assert "training backbone from scratch" in caplog.text
    with pytest.raises(FileNotFoundError, match="pretrained_path"):
        config_from_dict({})  # a valid default config...
        Backbone(name="resnet18", pretrained_path=str(tmp_path / "none.pth"), norm="frozen_bn", freeze_stem=True)
