"""The small recipe's mechanisms (issue 17 item 4), each pinned on a constructed example:
per-branch depth supervision, the depth map read at object centres, decode's ranking, the
optimiser's parameter groups, the direct-depth prior, and the depth bias / MAE figures."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from monodetr import (
    DepthBins,
    EncodedBoxes,
    HeadingCoder,
    LayerPrediction,
    MonoDETROutput,
    build_model,
    config_from_dict,
)
from monodetr.config import LossConfig
from monodetr.decode import decode_detections
from monodetr.depth_predictor import DepthPredictor
from monodetr.diagnostics import matched_depth_errors, summarise_depth_errors
from monodetr.heads import LayerHeads
from monodetr.losses import BRANCH_TERMS, _layer_losses
from monodetr.model import sample_at_centres

from plot_train.data.kitti.objects import KittiObject
from plot_train.train.lightning_module import parameter_groups
from plot_train.train.standalone import beats_raw, depth_errors
from tests.detector.conftest import TINY_MODEL


def _prediction(Q: int, depth_direct, depth_geo, depth_map, log_std=0.0) -> LayerPrediction:
    """One image, Q queries, each depth branch a leaf tensor that records its own gradient."""
    leaf = [torch.tensor([v], dtype=torch.float32).view(1, Q).clone().requires_grad_(True)
            for v in (depth_direct, depth_geo, depth_map)]
    d, g, m = leaf
    boxes = torch.tensor([[[0.5, 0.5, 0.1, 0.1, 0.1, 0.1]]]).expand(1, Q, 6).clone()
    return LayerPrediction(logits=torch.zeros(1, Q, 3), boxes=boxes, dims=torch.ones(1, Q, 3),
                           heading=torch.zeros(1, Q, 24), depth=(d + g + m) / 3,
                           depth_log_std=torch.full((1, Q), float(log_std)), depth_direct=d, depth_geo=g,
                           depth_map=m)


def _target(depth: float) -> EncodedBoxes:
    return EncodedBoxes(labels=torch.tensor([0]), boxes=torch.tensor([[0.5, 0.5, 0.1, 0.1, 0.1, 0.1]]),
                        depth=torch.tensor([depth]), dims=torch.ones(1, 3), heading_bin=torch.tensor([0]),
                        heading_res=torch.tensor([0.0]), boxes2d_px=torch.tensor([[10.0, 10.0, 20.0, 20.0]]))


def test_each_depth_branch_gets_its_own_gradient():
    """Direct 2 m under, geometric 1 m over, map 30 m over a 20 m target: each branch term pulls its
    own estimate toward the target, sqrt(2) exp(-s) sign(error) per box, whatever the others do;
    the geometric estimate has no term of its own (its depth gradient would bend the 2D box)."""
    pred = _prediction(1, 18.0, 21.0, 50.0, log_std=0.5)
    idx = [(torch.tensor([0]), torch.tensor([0]))]
    out = _layer_losses(pred, [_target(20.0)], idx, 1.0, LossConfig(depth_branch_weight=1.0), 12)
    assert set(BRANCH_TERMS) <= set(out)
    scale = math.sqrt(2) * math.exp(-0.5)
    assert "depth_geo" not in out
    for name, fld, sign in (("depth_direct", "depth_direct", -1), ("depth_centre", "depth_map", 1)):
        grads = torch.autograd.grad(out[name], [pred.depth_direct, pred.depth_geo, pred.depth_map],
                                    allow_unused=True, retain_graph=True)
        own = {"depth_direct": 0, "depth_geo": 1, "depth_map": 2}[fld]
        assert grads[own].item() == pytest.approx(sign * scale, rel=1e-4)
        assert all(g is None or g.abs().item() == 0 for i, g in enumerate(grads) if i != own)
    assert out["depth_direct"].item() == pytest.approx(scale * 2.0, rel=1e-4)


def test_official_loss_supervises_the_mean_only():
    """Weight 0 (official): no branch terms; a direct branch 10 m under and a map 10 m over a 20 m
    target cancel in the mean, and the mean's loss gives the two the same gradient (1/3 each)."""
    pred = _prediction(1, 10.0, 20.0, 30.0)
    idx = [(torch.tensor([0]), torch.tensor([0]))]
    out = _layer_losses(pred, [_target(20.0)], idx, 1.0, LossConfig(), 12)
    assert not set(BRANCH_TERMS) & set(out)
    assert out["depth"].item() == pytest.approx(0.0, abs=1e-4)  # |mean - 20| = 0, s = 0


def test_depth_map_is_read_at_the_pixel_under_the_centre():
    """A 4 x 8 map whose pixel (r, c) holds 10 r + c: the centre of pixel (r, c), at image fraction
    ((c + 0.5) / 8, (r + 0.5) / 4), reads exactly 10 r + c with align_corners False; the official
    True reads a point up to half a pixel away (not the pixel's value except at the middle)."""
    H, W = 4, 8
    m = (10 * torch.arange(H)[:, None] + torch.arange(W)[None, :]).float()[None]
    rr, cc = torch.meshgrid(torch.arange(H), torch.arange(W), indexing="ij")
    centres = torch.stack([(cc.flatten() + 0.5) / W, (rr.flatten() + 0.5) / H], -1)[None].float()
    exact = sample_at_centres(m, centres, align_corners=False)
    assert torch.allclose(exact, m.flatten()[None], atol=1e-5)
    official = sample_at_centres(m, centres, align_corners=True)
    assert (official - m.flatten()[None]).abs().max() > 0.4


def test_in_range_depth_ignores_the_out_of_range_bin():
    """Logits with 90 % of the mass on the out-of-range bin and the rest on bin 20: the weighted
    depth is pulled toward 60 m, the in-range expectation is bin 20's value exactly."""
    bins = DepthBins(num_bins=80, depth_min=1e-3, depth_max=60.0)
    dp = DepthPredictor(d_model=32, bins=bins, nheads=4, dim_feedforward=64, dropout=0.0, num_layers=1)
    with torch.no_grad():
        dp.classifier.weight.zero_()
        dp.classifier.bias.fill_(-50.0)
        dp.classifier.bias[80] = math.log(0.9)
        dp.classifier.bias[20] = math.log(0.1)
    feats = [torch.randn(1, 32, 8, 16), torch.randn(1, 32, 4, 8), torch.randn(1, 32, 2, 4)]
    out = dp(feats, torch.zeros(1, 32, 4, 8))
    v = bins.values()
    assert torch.allclose(out.in_range_depth, torch.full((1, 4, 8), float(v[20])), atol=1e-4)
    assert torch.allclose(out.weighted_depth, torch.full((1, 4, 8), float(0.9 * 60 + 0.1 * v[20])), atol=1e-3)


def test_model_samples_the_in_range_map_when_asked():
    torch.manual_seed(0)
    cfg = config_from_dict({**TINY_MODEL, "depth": {"sample_in_range": True, "align_corners": False}})
    m = build_model(cfg).eval()
    P2 = torch.tensor([[[100.0, 0, 64, 0], [0, 100.0, 32, 0], [0, 0, 1, 0]]])
    with torch.no_grad():
        out = m(torch.zeros(1, 3, 64, 128), P2)
        # the same read by hand from the in-range map at the final boxes' centres
        srcs = m.input_proj(m.backbone(torch.zeros(1, 3, 64, 128)))
        dep = m.depth_predictor(srcs[:3], m.position(srcs[1]))
    want = sample_at_centres(dep.in_range_depth, out.final.boxes[..., :2], align_corners=False)
    assert torch.allclose(out.final.depth_map, want, atol=1e-4)
    assert (out.final.depth_map < cfg.depth.depth_max).all()


@pytest.mark.parametrize("fusion", ["direct_geo_map", "direct_map"])
def test_final_depth_averages_the_estimates_the_config_names(fusion):
    """Official: the mean of direct, geometric and map (``depth_ave``); ``direct_map``: the mean of
    the direct and map estimates, the geometric one still reported. Every layer, exactly."""
    torch.manual_seed(0)
    m = build_model(config_from_dict({**TINY_MODEL, "depth": {"fusion": fusion}})).eval()
    P2 = torch.tensor([[[100.0, 0, 64, 0], [0, 100.0, 32, 0], [0, 0, 1, 0]]])
    with torch.no_grad():
        out = m(torch.rand(1, 3, 64, 128), P2)
    for layer in [*out.aux, out.final]:
        parts = [layer.depth_direct, layer.depth_map] + ([layer.depth_geo] if fusion == "direct_geo_map" else [])
        assert torch.allclose(layer.depth, sum(parts) / len(parts), rtol=1e-6)
        assert not torch.allclose(layer.depth_geo, layer.depth_direct)  # the estimates differ, so the test can fail


def test_unknown_depth_fusion_is_refused_with_the_field_named():
    with pytest.raises(ValueError, match="model.depth.fusion"):
        config_from_dict({**TINY_MODEL, "depth": {"fusion": "median"}})


def _output(class_logit: list[float], log_std: list[float]) -> MonoDETROutput:
    Q = len(class_logit)
    logits = torch.full((1, Q, 3), -20.0)
    logits[0, :, 0] = torch.tensor(class_logit)
    d = torch.full((1, Q), 20.0)
    boxes = torch.tensor([[0.5, 0.5, 0.1, 0.1, 0.1, 0.1]]).expand(1, Q, 6).clone()
    final = LayerPrediction(logits=logits, boxes=boxes, dims=torch.ones(1, Q, 3), heading=torch.zeros(1, Q, 24),
                            depth=d, depth_log_std=torch.tensor([log_std]), depth_direct=d, depth_geo=d, depth_map=d)
    return MonoDETROutput(final=final, aux=[], depth_logits=torch.zeros(1, 81, 4, 8),
                          weighted_depth=torch.zeros(1, 4, 8), groups=1)


def test_decode_ranks_by_class_probability_times_depth_confidence():
    """Class probability 0.6 with log-std -1 (score 0.6 e = 1.63) against 0.5 with log-std -2
    (0.5 e^2 = 3.69): the official product ranks the second first; a cap at 1 would tie both at
    their class probabilities and rank the first first."""
    p = [0.6, 0.5]
    out = _output([math.log(v / (1 - v)) for v in p], [-1.0, -2.0])
    P2 = torch.tensor([[[100.0, 0, 64, 0], [0, 100.0, 32, 0], [0, 0, 1, 0]]])
    det = decode_detections(out, P2, (64, 128), num_queries=2, heading=HeadingCoder(), threshold=0.2)[0]
    assert det.scores.tolist() == pytest.approx([0.6 * math.e, 0.5 * math.e ** 2], rel=1e-5)
    assert det.class_scores.tolist() == pytest.approx(p, rel=1e-5)
    assert det.scores[1] > det.scores[0]  # the ranking AP reads


def test_no_weight_decay_on_biases_and_optionally_on_norms():
    torch.manual_seed(0)
    m = build_model(config_from_dict(TINY_MODEL))
    names = {id(p): n for n, p in m.named_parameters()}
    norm_ids = {id(p) for mod in m.modules() if isinstance(mod, (torch.nn.GroupNorm, torch.nn.LayerNorm))
                for p in mod.parameters(recurse=False)}
    assert norm_ids
    for decay_norms in (True, False):
        decay, no_decay = parameter_groups(m, weight_decay=1e-4, decay_norms=decay_norms)
        assert decay["weight_decay"] == 1e-4 and no_decay["weight_decay"] == 0.0
        d = {id(p) for p in decay["params"]}
        nd = {id(p) for p in no_decay["params"]}
        assert not d & nd and d | nd == set(names)  # every parameter once
        assert not any("bias" in names[i] for i in d)  # official: biases never decay
        norm_scales = {i for i in norm_ids if "bias" not in names[i]}
        assert (norm_scales <= nd) == (not decay_norms) and (norm_scales <= d) == decay_norms


def test_direct_depth_prior_sets_the_starting_depth():
    h = LayerHeads(d_model=32, num_classes=3, num_heading_bins=12, dims_prior=(1.5, 1.6, 3.9), direct_depth_prior=20.0)
    b = h.depth.layers[-1].bias[0]
    assert (1 / torch.sigmoid(b) - 1).item() == pytest.approx(20.0, rel=1e-5)
    with pytest.raises(ValueError, match="direct_depth_prior"):
        config_from_dict({"direct_depth_prior": 0.0})


def test_matched_depth_errors_per_branch():
    pred = _prediction(2, [18.0, 5.0], [21.0, 5.0], [50.0, 5.0])
    idx = [(torch.tensor([0]), torch.tensor([0]))]
    e = matched_depth_errors(pred, [_target(20.0)], idx)
    assert e["direct"].tolist() == pytest.approx([-2.0])
    assert e["geo"].tolist() == pytest.approx([1.0])
    assert e["map"].tolist() == pytest.approx([30.0])
    assert e["mean"].tolist() == pytest.approx([(18 + 21 + 50) / 3 - 20])
    s = summarise_depth_errors({k: [v, -v] for k, v in e.items()})
    assert s["depth_n"] == 2 and s["depth_bias/map"] == pytest.approx(0.0) and s["depth_mae/map"] == pytest.approx(30.0)


def _car(z: float, bbox, score=None) -> KittiObject:
    return KittiObject(type="Car", truncated=0.0, occluded=0, alpha=0.0, bbox=np.array(bbox, float),
                       dims=np.array([1.5, 1.6, 3.9]), location=np.array([0.0, 1.6, z]), ry=0.0, score=score)


def test_depth_errors_match_in_2d_and_measure_z():
    gt = {"a": [_car(10.0, [0, 0, 100, 100]), _car(30.0, [200, 0, 240, 40])], "b": [_car(20.0, [0, 0, 50, 50])]}
    det = {"a": [_car(12.0, [5, 5, 100, 100]), _car(99.0, [400, 0, 440, 40])], "b": [_car(19.0, [0, 0, 50, 50])]}
    r = depth_errors(gt, det)
    assert (r["n_gt"], r["n"]) == (3, 2)  # the 30 m car has no detection overlapping it
    assert r["bias"] == pytest.approx((2.0 - 1.0) / 2) and r["mae"] == pytest.approx(1.5)
    assert depth_errors(gt, {})["bias"] is None


def test_beats_raw_is_computed_from_the_numbers():
    def full(m):
        return {"Car": {"3d": {"R40": {"0.5": [0.0, m, 0.0], "0.3": [0.0, 50.0, 0.0]}}}}

    assert beats_raw({"raw_full": full(10.0), "trained_full": full(12.5)})["beats"] is True
    assert beats_raw({"raw_full": full(10.0), "trained_full": full(10.0)})["beats"] is False
    assert beats_raw({"raw_full": full(10.0)})["beats"] is False


def test_same_seed_same_machine_gives_identical_runs(synthetic_kitti, tmp_path):
    """Reproducible on one machine (same threads, same BLAS): two fits of the small recipe's switches
    with the same seed give bitwise-equal weights, validation AP and depth figures. (Another thread
    count or CPU changes float summation order; that is measured in docs/RESULTS.md, not promised.)"""
    import torch

    from plot_train.train.config import config_from_dict as train_config
    from plot_train.train.runner import fit

    model = dict(TINY_MODEL, num_classes=1, direct_depth_prior=20.0,
                 depth={"align_corners": False, "sample_in_range": True}, loss={"depth_branch_weight": 1.0})
    cfg = train_config({"seed": 0, "model": model,
                        "data": {"root": str(synthetic_kitti), "train_split": "all", "val_split": "all",
                                 "resolution": [128, 64], "classes": ["Car"], "batch_size": 2, "num_workers": 0},
                        "optim": {"decay_norms": False},
                        "trainer": {"max_epochs": 1, "log_every_n_steps": 1}, "eval": {"iou_thresholds": [0.5]}})
    a = fit(cfg, tmp_path / "a", progress=False)
    b = fit(cfg, tmp_path / "b", progress=False)
    assert a.val_ap and a.val_ap == pytest.approx(b.val_ap, nan_ok=True, abs=0)
    assert a.val_depth["depth_n"] > 0 and a.val_depth == b.val_depth
    sa, sb = a.module.state_dict(), b.module.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)


def test_demo_verdict_says_beats_only_when_the_numbers_do():
    from plot_train.demo import verdict

    def full(m5, m3):
        return {"Car": {"3d": {"R40": {"0.5": [0.0, m5, 0.0], "0.3": [0.0, m3, 0.0]}}}}

    win = verdict({"raw_full": full(30.0, 60.0), "trained_full": full(41.0, 55.0)})
    assert "AP_3D@0.5 Mod. 41.00 vs raw 30.00: the detector beats" in win
    assert "AP_3D@0.3 Mod. 55.00 vs raw 60.00: the detector does NOT beat" in win
    assert "not measured" in verdict({"raw_full": full(30.0, 60.0)})


def test_initial_box_sets_the_first_layers_box_size():
    """initial_box (0.09, 0.2): the first box head starts at l = r = 0.045 of the width and t = b =
    0.1 of the height; official (None) at sigmoid(-2) = 0.119 for all four."""
    torch.manual_seed(0)
    m = build_model(config_from_dict({**TINY_MODEL, "initial_box": [0.09, 0.2]}))
    assert torch.sigmoid(m.heads[0].box.layers[-1].bias[2:]).tolist() == pytest.approx([0.045, 0.045, 0.1, 0.1])
    official = build_model(config_from_dict(TINY_MODEL))
    assert official.heads[0].box.layers[-1].bias[2:].tolist() == [-2.0] * 4
    with pytest.raises(ValueError, match="initial_box"):
        config_from_dict({"initial_box": [0.1]})


def test_demo_seed_flag_changes_the_detector_seed_only(tmp_path):
    import argparse

    from plot_train.demo import _demo_config

    base, world = _demo_config(argparse.Namespace(config=None, quick=False, max_epochs=None, seed=None), tmp_path)
    seeded, world3 = _demo_config(argparse.Namespace(config=None, quick=False, max_epochs=None, seed=3), tmp_path)
    assert seeded.seed == 3 and base.seed == 0
    assert world3 == world and seeded.pseudo == base.pseudo  # same world, same labels


def test_regnet_backbone_gives_the_three_levels_and_loads_a_local_checkpoint(tmp_path):
    """RegNetX-400MF (the CPU recipe's body): stride 8 / 16 / 32 maps with the widths the input
    projection is built for, GroupNorm groups that divide every width (400 = 16 x 25), a torchvision
    state_dict loaded from a local file, and the stride-4 part frozen by freeze_stem."""
    import torchvision
    from monodetr.backbone import _CHANNELS, Backbone

    torch.manual_seed(0)
    bb = Backbone(name="regnet_x_400mf", pretrained_path=None, norm="group_norm", freeze_stem=False)
    feats = bb(torch.randn(2, 3, 64, 128))
    assert bb.channels == _CHANNELS["regnet_x_400mf"] == (64, 160, 400)
    assert [tuple(f.shape) for f in feats] == [(2, 64, 8, 16), (2, 160, 4, 8), (2, 400, 2, 4)]
    norms = [m for m in bb.modules() if isinstance(m, torch.nn.GroupNorm)]
    assert norms and all(m.num_channels % m.num_groups == 0 for m in norms)
    assert {m.num_groups for m in norms if m.num_channels == 400} == {16}

    ref = torchvision.models.regnet_x_400mf(weights=None)
    path = tmp_path / "regnet.pth"
    torch.save(ref.state_dict(), path)
    loaded = Backbone(name="regnet_x_400mf", pretrained_path=str(path), norm="frozen_bn", freeze_stem=True)
    torch.testing.assert_close(loaded.layer4[0].proj[0].weight, ref.trunk_output.block4[0].proj[0].weight)
    assert not any(p.requires_grad for p in loaded.stem.parameters())
    assert all(p.requires_grad for p in loaded.layer2.parameters())


def test_ema_weights_are_the_exponential_average_of_every_step(synthetic_kitti, tmp_path, monkeypatch):
    """optim.ema_decay: the weights a fit ends with (and writes as last.ckpt's state_dict) are
    e_1 = w_1, e_k = d e_(k-1) + (1 - d) w_k over the raw weights w_k after each optimizer step;
    the raw weights stay in the checkpoint for resuming."""
    import lightning as L

    from plot_train.train import build
    from plot_train.train.config import config_from_dict as train_config
    from plot_train.train.runner import fit

    raw_steps = []

    class Record(L.Callback):
        def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
            raw_steps.append({k: v.detach().clone() for k, v in pl_module.named_parameters()})

    decay = 0.8
    cfg = train_config({"seed": 0, "model": dict(TINY_MODEL, num_classes=1),
                        "data": {"root": str(synthetic_kitti), "train_split": "all", "val_split": "all",
                                 "resolution": [128, 64], "classes": ["Car"], "batch_size": 2, "num_workers": 0},
                        "optim": {"ema_decay": decay},
                        "trainer": {"max_epochs": 2, "log_every_n_steps": 1}, "eval": {"iou_thresholds": [0.5]}})
    original = build._callbacks
    monkeypatch.setattr(build, "_callbacks", lambda *a, **k: [Record(), *original(*a, **k)])
    result = fit(cfg, tmp_path / "ema", progress=False)
    assert len(raw_steps) >= 4  # two epochs, a validation (on the average) between them
    expected = dict(raw_steps[0])
    for w in raw_steps[1:]:
        expected = {k: decay * expected[k] + (1 - decay) * w[k] for k in expected}
    final = dict(result.module.named_parameters())
    name = "model.backbone.layer4.1.conv2.weight"
    assert not torch.allclose(final[name], raw_steps[-1][name])  # it is not the last step's weights
    for k in expected:
        torch.testing.assert_close(final[k].detach(), expected[k], rtol=1e-5, atol=1e-6)
    ckpt = torch.load(result.last_checkpoint, map_location="cpu", weights_only=False)
    torch.testing.assert_close(ckpt["state_dict"][name], expected[name], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(ckpt["current_model_state"][name], raw_steps[-1][name])


def _learning_rates(epochs: int, **optim) -> list[float]:
    """The learning rate the module's scheduler gives each epoch, stepped as Lightning steps an
    ``interval: epoch`` scheduler (once after every epoch)."""
    import warnings

    from plot_train.train.lightning_module import MonoDETRModule

    module = MonoDETRModule(model_config=TINY_MODEL, classes=("Car", "Pedestrian", "Cyclist"), **optim)
    conf = module.configure_optimizers()
    opt, sched = conf["optimizer"], conf["lr_scheduler"]["scheduler"]
    lrs = []
    with warnings.catch_warnings():  # no optimizer.step() here: only the schedule is read
        warnings.simplefilter("ignore", UserWarning)
        for _ in range(epochs):
            lrs.append(opt.param_groups[0]["lr"])
            sched.step()
    return lrs


def test_warmup_rises_along_monodetr_cosine_then_decays_at_the_milestones():
    """MonoDETR's ``CosineWarmupLR`` (5 epochs from 1e-5): epoch e < 5 trains at
    1e-5 + (lr - 1e-5) (1 - cos(pi e / 5)) / 2, epoch 5 at lr; the step decay then falls at the
    configured training epoch. Values for lr 1e-3 written out: cos(pi/5) = 0.809017,
    cos(2 pi/5) = 0.309017."""
    lrs = _learning_rates(10, lr=1e-3, decay_rate=0.1, decay_epochs=(8,), warmup_epochs=5, warmup_init_lr=1e-5)
    span = 1e-3 - 1e-5
    expected = [1e-5, 1e-5 + span * (1 - 0.809017) / 2, 1e-5 + span * (1 - 0.309017) / 2,
                1e-5 + span * (1 + 0.309017) / 2, 1e-5 + span * (1 + 0.809017) / 2, 1e-3, 1e-3, 1e-3, 1e-4, 1e-4]
    assert lrs == pytest.approx(expected, rel=1e-5)


def test_no_warmup_keeps_the_official_step_schedule():
    """warmup_epochs 0 (official) is the plain MultiStepLR of every earlier run."""
    assert _learning_rates(6, lr=2e-4, decay_rate=0.1, decay_epochs=(2, 4)) == \
        pytest.approx([2e-4, 2e-4, 2e-5, 2e-5, 2e-6, 2e-6], rel=1e-9)


def test_warmup_schedule_survives_a_checkpoint_round_trip(tmp_path):
    """A resumed run continues the warmup where it stopped: the scheduler's state (its factor a
    dataclass, not a closure) pickles and loads into a fresh scheduler."""
    from plot_train.train.lightning_module import MonoDETRModule

    kw = dict(model_config=TINY_MODEL, classes=("Car", "Pedestrian", "Cyclist"), lr=1e-3, warmup_epochs=4,
              warmup_init_lr=0.0, decay_epochs=(6,))
    first = MonoDETRModule(**kw).configure_optimizers()
    first["optimizer"].step()
    for _ in range(2):
        first["lr_scheduler"]["scheduler"].step()
    torch.save(first["lr_scheduler"]["scheduler"].state_dict(), tmp_path / "sched.pt")
    second = MonoDETRModule(**kw).configure_optimizers()
    second["lr_scheduler"]["scheduler"].load_state_dict(torch.load(tmp_path / "sched.pt", weights_only=False))
    second["optimizer"].step()
    second["lr_scheduler"]["scheduler"].step()
    assert second["optimizer"].param_groups[0]["lr"] == pytest.approx(1e-3 * (1 - math.cos(math.pi * 3 / 4)) / 2)


@pytest.mark.parametrize("optim, field", [({"warmup_epochs": -1}, "warmup_epochs"),
                                          ({"warmup_epochs": 2.5}, "warmup_epochs"),
                                          ({"warmup_epochs": 5, "warmup_init_lr": 1e-3, "lr": 1e-3}, "warmup_init_lr")])
def test_bad_warmup_is_refused_with_the_field_named(optim, field):
    from plot_train.train.config import config_from_dict

    with pytest.raises(ValueError, match=f"optim.{field}"):
        config_from_dict({"optim": optim}, "cfg.yaml")
