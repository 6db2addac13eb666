"""Shapes, finite losses, empty / NaN-free behaviour, config validation."""

from __future__ import annotations

import pytest
import torch
from monodetr import (
    EncodedBoxes,
    build_criterion,
    build_model,
    config_from_dict,
    decode_detections,
    encode_boxes,
)

from .conftest import TINY_MODEL

P2 = torch.tensor([[150.0, 0, 64, 10], [0, 150, 32, 0], [0, 0, 1, 0.005]])


def _target(heading):
    return encode_boxes(labels=torch.tensor([0, 2]), location=torch.tensor([[1.0, 1.6, 12.0], [-3.0, 1.7, 25.0]]),
                        dims=torch.tensor([[1.5, 1.6, 3.9], [1.7, 0.6, 1.8]]), ry=torch.tensor([0.3, -2.0]),
                        boxes2d_px=torch.tensor([[65.0, 20, 95, 40], [35.0, 21, 48, 30]]), P2=P2,
                        image_size=(64, 128), heading=heading)


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    cfg = config_from_dict(TINY_MODEL)
    return build_model(cfg), build_criterion(cfg), cfg


def test_output_shapes_train_and_eval(model):
    m, crit, cfg = model
    x = torch.randn(2, 3, 64, 128)
    P = P2.expand(2, 3, 4)
    m.train()
    out = m(x, P)
    Q = cfg.num_queries * cfg.group_num
    assert out.groups == cfg.group_num
    assert out.final.logits.shape == (2, Q, 3) and out.final.boxes.shape == (2, Q, 6)
    assert out.final.dims.shape == (2, Q, 3) and out.final.heading.shape == (2, Q, 24)
    assert out.final.depth.shape == (2, Q) and out.final.depth_log_std.shape == (2, Q)
    assert len(out.aux) == cfg.dec_layers - 1
    assert out.depth_logits.shape == (2, 81, 4, 8) and out.weighted_depth.shape == (2, 4, 8)
    m.eval()
    with torch.no_grad():
        out = m(x, P)
    assert out.final.logits.shape[1] == cfg.num_queries and out.groups == 1


def test_losses_finite_and_backward(model):
    m, crit, _ = model
    m.train()
    x = torch.randn(2, 3, 64, 128)
    out = m(x, P2.expand(2, 3, 4))
    losses = crit(out, [_target(m.heading_coder), EncodedBoxes.empty()], 64)
    expected = {"class", "box", "giou", "center", "depth", "dims", "heading", "depth_map"}
    assert expected <= set(losses.terms) and "aux0/class" in losses.terms
    assert all(torch.isfinite(v) for v in losses.terms.values())
    m.zero_grad()
    losses.total.backward()
    grads = [p.grad for p in m.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)


def test_empty_targets_nan_free(model):
    m, crit, cfg = model
    m.train()
    out = m(torch.zeros(1, 3, 64, 128), P2.expand(1, 3, 4))
    losses = crit(out, [EncodedBoxes.empty()], 64)
    assert torch.isfinite(losses.total)
    losses.total.backward()
    m.eval()
    with torch.no_grad():
        out = m(torch.zeros(1, 3, 64, 128), P2.expand(1, 3, 4))
    det = decode_detections(out, P2.expand(1, 3, 4), (64, 128), num_queries=cfg.num_queries,
                            heading=m.heading_coder, threshold=0.0)[0]
    assert len(det) == min(50, cfg.num_queries * 3)
    for f in ("scores", "location", "dims", "ry", "boxes2d"):
        assert torch.isfinite(getattr(det, f)).all()
    assert (det.scores >= 0).all() and ((det.class_scores <= 1) & (det.class_scores >= 0)).all()


def test_decode_threshold_drops_low_scores(model):
    m, _, cfg = model
    m.eval()
    with torch.no_grad():
        out = m(torch.zeros(1, 3, 64, 128), P2.expand(1, 3, 4))
    # fresh heads sit at the focal prior p = 0.01 < 0.2: nothing survives the official threshold
    det = decode_detections(out, P2.expand(1, 3, 4), (64, 128), num_queries=cfg.num_queries, heading=m.heading_coder)
    assert len(det[0]) == 0


def test_config_unknown_key_is_named():
    with pytest.raises(ValueError, match="num_querys"):
        config_from_dict({"num_querys": 3})
    with pytest.raises(ValueError, match=r"model\.backbone.*depthh"):
        config_from_dict({"backbone": {"depthh": 1}})


def test_bad_input_shapes_fail_at_the_door(model):
    m, _, _ = model
    with pytest.raises(ValueError, match="multiples of 32"):
        m(torch.zeros(1, 3, 100, 128), P2.expand(1, 3, 4))
    with pytest.raises(ValueError, match="P2"):
        m(torch.zeros(1, 3, 64, 128), torch.zeros(1, 3, 3))
