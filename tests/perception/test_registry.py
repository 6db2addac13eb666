"""build_perception / build_*: names -> backends, options, context, and one clear error each."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import numpy as np
import pytest

from plot_train.perception.arguments import parse_options
from plot_train.perception.registry import (
    DEPTHS,
    SEGMENTERS,
    TRACKERS,
    BackendUnavailable,
    build_depth,
    build_perception,
    build_segmenter,
    build_tracker,
    weight_layout,
)

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
OBJECT = SHARED / "kitti_object_tiny" / "training"
RAW = SHARED / "kitti_raw_clip"


def test_unknown_names_list_the_known_ones():
    with pytest.raises(ValueError, match="unknown segmenter backend 'yolo'.*grounded-sam"):
        build_segmenter("yolo")
    with pytest.raises(ValueError, match="unknown depth backend 'midas'.*hf-depth"):
        build_depth("midas")
    with pytest.raises(ValueError, match="unknown tracker backend 'raft'.*cotracker"):
        build_tracker("raft")
    assert set(SEGMENTERS) == {"sim", "boxes", "grounded-sam", "none"}
    assert set(DEPTHS) == {"sim", "lidar", "hf-depth", "unidepth", "moge"}
    assert set(TRACKERS) == {"sim", "flow", "cotracker", "alltracker"}


def test_segmenter_none_and_flow_tracker():
    assert build_segmenter("none") is None
    with pytest.raises(ValueError, match="takes no options"):
        build_segmenter("none", options={"x": 1})
    trk = build_tracker("flow", options={"preset": "fast"})
    assert trk.name == "flow" and trk.identity()["preset"] == "fast"
    assert trk.identity()["name"] == "flow-dis"  # the cache keys' and sidecars' name from before the registry
    with pytest.raises(ValueError, match="perception backend 'flow': bad options \\['nonsense'\\]"):
        build_tracker("flow", options={"nonsense": 1})


def test_weights_layout_errors_name_the_place(tmp_path):
    from plot_train.perception.depth_models import HFDepth, MoGeDepth
    from plot_train.perception.grounded_sam import GroundedSam
    from plot_train.perception.point_trackers import CoTracker3

    with pytest.raises(BackendUnavailable, match="--weights DIR with DIR/cotracker3.pth"):
        CoTracker3.weights[0].locate(None, backend="cotracker")
    with pytest.raises(BackendUnavailable, match=f"{tmp_path / 'moge' / 'model.pt'}"):
        MoGeDepth.weights[0].locate(tmp_path, backend="moge")
    with pytest.raises(BackendUnavailable, match="option path="):
        HFDepth.weights[0].locate(tmp_path, tmp_path / "elsewhere", backend="hf-depth")
    (tmp_path / "sam").mkdir()
    with pytest.raises(BackendUnavailable, match="has no config.json"):
        GroundedSam.SAM_WEIGHTS.locate(tmp_path, backend="grounded-sam")
    with pytest.raises(BackendUnavailable, match="option sam_path="):
        GroundedSam.SAM_WEIGHTS.locate(tmp_path, tmp_path / "nope", backend="grounded-sam")
    (tmp_path / "sam" / "config.json").write_text("{}")
    assert GroundedSam.SAM_WEIGHTS.locate(tmp_path, backend="grounded-sam") == tmp_path / "sam"
    # the layout the docs and every user's weights folder follow (docs/label_your_own_video.md)
    assert [(key, spec.sub_path) for _, key, spec in weight_layout()] == [
        ("grounded-sam", "grounding-dino"), ("grounded-sam", "sam"), ("hf-depth", "depth"), ("unidepth", "unidepth"),
        ("moge", "moge/model.pt"), ("cotracker", "cotracker3.pth"), ("alltracker", "alltracker.pth")]


def test_build_perception_fails_once_before_running_anything(tmp_path):
    # depth is built first: its missing weights are the one error, named with the expected path
    with pytest.raises(BackendUnavailable, match="DIR/depth"):
        build_perception(segmenter="grounded-sam", depth="hf-depth", tracker="flow", weights=tmp_path)
    with pytest.raises(BackendUnavailable, match="grounding-dino"):
        build_perception(segmenter="grounded-sam", depth="lidar", tracker="flow", weights=tmp_path,
                         sequences=[])
    with pytest.raises(ValueError, match="needs sequences="):
        build_perception(segmenter="none", depth="lidar", tracker="flow")
    with pytest.raises(ValueError, match="needs world="):
        build_perception(segmenter="sim", depth="sim", tracker="sim")
    # no default inside the builder: the callers choose (registry.default_backends, the shorthands)
    with pytest.raises(ValueError, match=r"no backend named for \['tracker'\]"):
        build_perception(segmenter="none", depth="lidar", sequences=[])


def test_build_perception_with_transformers_depth(tmp_path):
    pytest.importorskip("transformers")
    import torch
    import transformers

    bb = transformers.Dinov2Config(image_size=28, patch_size=14, hidden_size=16, num_hidden_layers=4,
                                   num_attention_heads=2, intermediate_size=16, reshape_hidden_states=False,
                                   out_features=["stage1", "stage2", "stage3", "stage4"])
    cfg = transformers.DepthAnythingConfig(backbone_config=bb, reassemble_hidden_size=16,
                                           neck_hidden_sizes=[8, 8, 16, 16], fusion_hidden_size=8,
                                           head_hidden_size=8, depth_estimation_type="metric", max_depth=80)
    torch.manual_seed(0)
    transformers.DepthAnythingForDepthEstimation(cfg).save_pretrained(str(tmp_path / "depth"))
    transformers.DPTImageProcessor(size={"height": 28, "width": 28}, keep_aspect_ratio=True,
                                   ensure_multiple_of=14).save_pretrained(str(tmp_path / "depth"))
    perc = build_perception(segmenter="none", depth="hf-depth", tracker="flow", weights=tmp_path, device="cpu",
                            depth_options={"max_depth": 60.0})
    assert perc.segmenter is None and perc.depth.name == "hf-depth" and perc.tracker.name == "flow"
    ident = perc.identity()
    assert ident["segmenter"] is None and ident["depth"]["max_depth"] == 60.0 and ident["tracker"]["name"] == "flow-dis"
    from plot_train.data.frames import Frame

    frame = Frame(image=np.zeros((40, 90, 3), np.uint8), K=np.eye(3), key=("s", 0))
    d = perc.depth.estimate(frame).depth
    assert d.shape == (40, 90) and d.dtype == np.float32 and (d >= 0).all() and d.max() <= 60.0


def test_registry_builds_cotracker_from_weights(monkeypatch, tmp_path):
    seen = {}

    class FakePredictor:
        def __init__(self, checkpoint, offline=True, window_len=60):
            seen.update(checkpoint=checkpoint, offline=offline, window_len=window_len)

        def to(self, device):
            seen["device"] = device
            return self

        def eval(self):
            return self

    mod = types.ModuleType("cotracker.predictor")
    mod.CoTrackerPredictor = FakePredictor
    monkeypatch.setitem(sys.modules, "cotracker", types.ModuleType("cotracker"))
    monkeypatch.setitem(sys.modules, "cotracker.predictor", mod)
    with pytest.raises(BackendUnavailable, match="cotracker3.pth"):
        build_tracker("cotracker", weights=tmp_path)
    (tmp_path / "cotracker3.pth").write_bytes(b"x")
    trk = build_tracker("cotracker", weights=tmp_path, device="cpu", options={"window_len": 16, "max_frames": 8})
    assert trk.name == "cotracker" and trk.max_frames == 8
    assert seen == {"checkpoint": str(tmp_path / "cotracker3.pth"), "offline": True, "window_len": 16, "device": "cpu"}


def test_parse_options():
    got = parse_options(["box_threshold=0.35", "prompt=car. person.", "nms_iou=null", "fp16=true",
                         "max-frames=8", "path=/w/sam", "cls=Car"])
    assert got == {"box_threshold": 0.35, "prompt": "car. person.", "nms_iou": None, "fp16": True,
                   "max_frames": 8, "path": "/w/sam", "cls": "Car"}
    assert parse_options(["x=[1, 2]"]) == {"x": "[1, 2]"}  # only scalars are parsed
    with pytest.raises(ValueError, match="expected KEY=VALUE"):
        parse_options(["box_threshold"])


@pytest.mark.realdata
def test_boxes_segmenter_from_a_kitti_label_folder():
    if not (OBJECT / "label_2" / "000000.txt").exists():
        pytest.skip(f"real KITTI samples not found at {OBJECT}")
    from plot_train.data.frames import Frame

    seg = build_segmenter("boxes", options={"boxes": str(OBJECT / "label_2"), "erode_frac": 0.2})
    assert seg.name == "boxes" and seg.config.erode_frac == 0.2
    lines = [ln.split() for ln in (OBJECT / "label_2" / "000001.txt").read_text().splitlines() if ln.strip()]
    cars = [ln for ln in lines if ln[0] == "Car"]
    frame = Frame(image=np.zeros((375, 1242, 3), np.uint8), K=np.eye(3), key=("training", 1))
    inst = seg.segment(frame, ["Car"])
    assert inst.classes == ["Car"] * len(cars)
    np.testing.assert_allclose(np.sort(inst.boxes[:, 0]), np.sort([float(c[4]) for c in cars]), atol=1e-3)
    with pytest.raises(ValueError, match="needs the option boxes=PATH"):
        build_segmenter("boxes")
    with pytest.raises(FileNotFoundError, match="boxes path not found"):
        build_segmenter("boxes", options={"boxes": str(OBJECT / "nope")})


@pytest.mark.realdata
def test_lidar_depth_from_kitti_raw_sequences():
    if not RAW.exists():
        pytest.skip(f"real KITTI raw clip not found at {RAW}")
    from plot_train.data.loaders.kitti_raw import load_kitti_raw

    seqs = load_kitti_raw(RAW)
    dep = build_depth("lidar", sequences=seqs)
    assert dep.name == "lidar"
    frame = seqs[0].frame(0)
    d = dep.estimate(frame).depth
    assert d.shape == frame.image.shape[:2] and d.dtype == np.float32
    valid = d > 0
    assert 0.01 < valid.mean() < 0.5 and d[valid].max() < 120  # sparse metric depth, metres


@pytest.mark.parametrize("name", ["kitti_plot.yaml", "kitti360_plot.yaml"])
def test_paper_configs_load_with_the_paper_settings(name):
    import yaml

    from plot_train.perception.arguments import perception_settings
    from plot_train.plot.config import PlotConfig

    path = Path(__file__).resolve().parents[2] / "configs" / name
    data = yaml.safe_load(path.read_text())
    cfg = PlotConfig.from_dict(data["plot"], source=str(path))
    # PLOT.tex appendix "Hyperparameters for Pseudo-labeling"
    assert (cfg.window, cfg.camera.visibility_threshold, cfg.camera.background_max_depth, cfg.memory.hungarian_iou) == (20, 0.6, 50.0, 0.4)
    assert (cfg.memory.max_missed, cfg.memory.min_track_length, cfg.motion.moving_displacement, cfg.with_scale) == (4, 5, 2.0, False)
    per = perception_settings(data, source=str(path))
    assert (per["segmenter"], per["depth"], per["tracker"]) == ("grounded-sam", "unidepth", "alltracker")
    assert per["segmenter_options"]["box_threshold"] == 0.3 and per["segmenter_options"]["text_threshold"] == 0.25
    # the options are real constructor arguments of the adapters
    import inspect

    from plot_train.perception.grounded_sam import GroundedSam
    from plot_train.perception.point_trackers import AllTracker

    assert set(per["segmenter_options"]) <= set(inspect.signature(GroundedSam).parameters)
    assert set(per["tracker_options"]) <= set(inspect.signature(AllTracker).parameters)


def test_perception_settings_reject_bad_sections():
    from plot_train.perception.arguments import perception_settings

    with pytest.raises(ValueError, match="unknown perception key"):
        perception_settings({"perception": {"segmentr": "grounded-sam"}}, source="x.yaml")
    with pytest.raises(ValueError, match="perception.depth = 'midas'"):
        perception_settings({"depth": "midas"})
    with pytest.raises(ValueError, match="must be a mapping"):
        perception_settings({"tracker_options": [1, 2]})
    assert perception_settings({"depth_options": None}) == {"depth_options": {}}


def test_fingerprint_tells_checkpoints_apart(tmp_path):
    from plot_train.perception.weights import fingerprint

    a, b, c = tmp_path / "a" / "sam", tmp_path / "b" / "sam", tmp_path / "c" / "sam"
    for folder, cfg, weights in ((a, '{"hidden": 16}', b"0" * 100), (b, '{"hidden": 32}', b"0" * 100),
                                 (c, '{"hidden": 16}', b"0" * 100)):
        folder.mkdir(parents=True)
        (folder / "config.json").write_text(cfg)
        (folder / "model.safetensors").write_bytes(weights)
    assert fingerprint(a) == fingerprint(c) != fingerprint(b)  # same folder name, other model
    (tmp_path / "x.pth").write_bytes(b"1" * 10)
    (tmp_path / "y.pth").write_bytes(b"2" * 10)
    assert fingerprint(tmp_path / "x.pth") != fingerprint(tmp_path / "y.pth")
    assert fingerprint(tmp_path / "nope") == "missing"


def test_command_line_flags_over_config_over_defaults():
    import argparse

    import yaml

    from plot_train.perception.arguments import add_perception_arguments, perception_kwargs
    from plot_train.perception.registry import default_backends

    parser = argparse.ArgumentParser()
    add_perception_arguments(parser)
    with pytest.raises(ValueError, match="no segmenter backend named: pass --segmenter"):
        perception_kwargs(parser.parse_args([]))
    kw = perception_kwargs(parser.parse_args([]), defaults=default_backends(synthetic=False))
    assert (kw["segmenter"], kw["depth"], kw["tracker"], kw["device"]) == ("none", "lidar", "flow", "auto")
    cfg = yaml.safe_load((Path(__file__).resolve().parents[2] / "configs" / "kitti_plot.yaml").read_text())
    args = parser.parse_args(["--tracker", "flow", "--weights", "/w", "--segmenter-option", "box_threshold=0.35",
                              "--depth-option", "resolution_level=5"])
    kw = perception_kwargs(args, cfg)
    assert (kw["segmenter"], kw["depth"], kw["tracker"], kw["weights"]) == ("grounded-sam", "unidepth", "flow", "/w")
    assert kw["segmenter_options"]["box_threshold"] == 0.35  # the flag wins
    assert kw["segmenter_options"]["text_threshold"] == 0.25  # the config's value stays
    assert kw["segmenter_options"]["class_phrases"] == {"Car": ["car", "vehicle"], "Pedestrian": ["pedestrian"]}
    assert kw["depth_options"] == {"resolution_level": 5}
    assert kw["tracker_options"] == {}  # the config's AllTracker options do not go to the flow tracker
    with pytest.raises(SystemExit):
        parser.parse_args(["--depth", "midas"])
