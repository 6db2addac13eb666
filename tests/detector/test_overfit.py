"""Overfit a tiny detector on a handful of rendered frames; its predictions must then score on them.

Default test: a short run (loss must fall clearly). Slow test (-m slow): the full overfit, which
must reach high 2D and BEV AP on the training frames with the project's evaluator.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
import torch
from monodetr import build_criterion, build_model, config_from_dict, decode_detections

from plot_train.train.callbacks import kitti_ap
from plot_train.train.kitti_dataset import KittiDetectionDataset, collate
from plot_train.train.targets import detections_to_objects

from .conftest import SYN_H, SYN_W

OVERFIT_MODEL = {"d_model": 64, "nheads": 4, "enc_layers": 1, "dec_layers": 2, "dim_feedforward": 128,
                 "dropout": 0.0, "num_queries": 10, "group_num": 1, "num_classes": 1,
                 "backbone": {"name": "resnet18", "norm": "group_norm", "freeze_stem": False}}


def _evaluate(model, cfg, ds, batch):
    H, W = batch.images.shape[-2:]
    model.eval()
    with torch.no_grad():
        dets = decode_detections(model(batch.images, batch.P2), batch.P2, (H, W), num_queries=cfg.num_queries,
                                 heading=model.heading_coder, threshold=0.2)
    model.train()
    pred = {fid: detections_to_objects(d, classes=("Car",), net_to_image=n2i, image_wh=size)
            for fid, d, n2i, size in zip(batch.frame_ids, dets, batch.net_to_image, batch.image_sizes)}
    gt = {fid: ds.objects(fid) for fid in ds.ids}
    return kitti_ap(gt, pred, ("Car",), (0.5, 0.3)), pred, gt


def overfit(root, steps: int, lr: float = 1e-3, seed: int = 0, log=None, eval_every: int = 0,
            resolution: tuple[int, int] = (SYN_W, SYN_H), frames: list[str] | str = "all",
            return_predictions: bool = False):
    """Train on every frame of ``root`` (one batch) for ``steps`` steps; return (losses, AP dict).

    ``log(step, loss, seconds, ap_or_None)`` is called every 25 steps (with AP every ``eval_every``).
    """
    torch.manual_seed(seed)
    ds = KittiDetectionDataset(root=root, split=frames, resolution=resolution, classes=("Car",), augment=None)
    batch = collate([ds[i] for i in range(len(ds))])
    cfg = config_from_dict(OVERFIT_MODEL)
    model, crit = build_model(cfg), build_criterion(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    losses = []
    t0 = time.time()
    model.train()
    for step in range(steps):
        out = model(batch.images, batch.P2)
        loss = crit(out, batch.targets, resolution[1]).total
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        losses.append(loss.item())
        if log is not None and step % 25 == 0:
            ap = _evaluate(model, cfg, ds, batch)[0] if eval_every and step % eval_every == 0 else None
            log(step, loss.item(), time.time() - t0, ap)
    ap, pred, gt = _evaluate(model, cfg, ds, batch)
    return (losses, ap, pred, gt) if return_predictions else (losses, ap)


def test_short_overfit_loss_falls(synthetic_kitti):
    losses, _ = overfit(synthetic_kitti, steps=12, resolution=(128, 64), frames=["000000", "000001"])
    first, last = sum(losses[:3]) / 3, sum(losses[-3:]) / 3
    assert last < 0.6 * first, f"loss {first:.2f} -> {last:.2f}"


def _iou(a, b):
    lt, rb = np.maximum(a[:2], b[:2]), np.minimum(a[2:], b[2:])
    inter = np.prod(np.clip(rb - lt, 0, None))
    return inter / (np.prod(a[2:] - a[:2]) + np.prod(b[2:] - b[:2]) - inter)


def match_quality(gt, pred):
    """Greedy one-to-one matching by 2D IoU > 0.5 (highest score first) -> recall, precision and the
    median 3D centre error (m) of the matches."""
    tp, n_gt, n_pred, errs = 0, 0, 0, []
    for fid, gts in gt.items():
        used = set()
        n_gt += len(gts)
        for p in sorted(pred.get(fid, []), key=lambda o: -o.score):
            n_pred += 1
            cands = [(j, _iou(p.bbox, g.bbox)) for j, g in enumerate(gts) if j not in used]
            if cands:
                j, v = max(cands, key=lambda c: c[1])
                if v > 0.5:
                    used.add(j)
                    tp += 1
                    errs.append(float(np.linalg.norm(p.location - gts[j].location)))
    return tp / max(n_gt, 1), tp / max(n_pred, 1), float(np.median(errs)) if errs else float("inf")


@pytest.mark.slow
def test_overfit_reaches_high_ap(synthetic_kitti):
    """~200 steps; on this shared 2-core CPU about 10-20 min. The AP is compared with the
    evaluator's score of the ground truth itself (the ceiling), plus a plain matching check."""
    losses, ap, pred, gt = overfit(synthetic_kitti, steps=200, return_predictions=True)
    oracle = kitti_ap(gt, {f: [dataclasses.replace(o, score=0.9) for o in objs] for f, objs in gt.items()},
                      ("Car",), (0.5, 0.3))
    key2d, keybev = "AP2d_R40/Car/0.5/moderate", "APbev_R40/Car/0.3/moderate"
    print({k: round(v, 1) for k, v in ap.items() if "moderate" in k}, "oracle", oracle[key2d])
    assert ap[key2d] >= 0.8 * oracle[key2d], (ap, oracle)
    assert ap[keybev] >= 0.6 * oracle[keybev], (ap, oracle)
    recall, precision, err = match_quality(gt, pred)
    assert recall >= 0.8 and precision >= 0.7 and err < 1.5, (recall, precision, err)


def test_synthetic_frames_are_trainable(synthetic_kitti):
    """The rendered frames give targets: the official filters keep most of the cars."""
    ds = KittiDetectionDataset(root=synthetic_kitti, split="all", resolution=(SYN_W, SYN_H), classes=("Car",))
    n_labels = sum(len(ds.objects(f)) for f in ds.ids)
    n_targets = sum(len(ds[i].targets) for i in range(len(ds)))
    assert n_targets >= 0.8 * n_labels > 0
