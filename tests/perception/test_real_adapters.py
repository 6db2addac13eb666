"""Real-model adapters through their real loading paths, with tiny random models built here.

GroundingDINO, SAM and a metric Depth Anything are built by transformers from tiny configs,
saved with ``save_pretrained`` into a ``--weights`` folder laid out as the registry documents,
and loaded back through the adapters' ``from_weights`` on real KITTI frames. Expected outputs
are recomputed in the tests from direct calls of the same transformers models (the reference),
so thresholds are checked against what the model really scored.

UniDepth, MoGe-2, CoTracker3 and AllTracker are not pip-installable here; their adapters are
run against stand-in modules that implement the documented call (``infer`` / predictor /
``forward_sliding``) with known answers, checking our glue: units, K conversions, chunking.
"""

from __future__ import annotations

import math
import sys
import types
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
try:  # the stand-in tests below run without transformers; the tiny-model tests need it
    import transformers
except ImportError:  # pragma: no cover - transformers is in the dev extra
    transformers = None
needs_transformers = pytest.mark.skipif(transformers is None, reason="pip install transformers")

from plot_train.data.frames import Frame  # noqa: E402
from plot_train.perception.protocols import DepthPrediction, Instances, Tracks  # noqa: E402
from plot_train.perception.registry import BackendUnavailable, require_package  # noqa: E402

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "kitti_object_tiny" / "training"
VOCAB = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", ".", "car", "pedestrian", "cyclist", "person",
         "vehicle", "a", "tree"]


# --------------------------------------------------------------------------- fixtures
def _read_K(path: Path) -> np.ndarray:
    for line in path.read_text().splitlines():
        if line.startswith("P2:"):
            return np.array([float(v) for v in line.split()[1:13]]).reshape(3, 4)[:, :3]
    raise AssertionError(f"{path}: no P2")


@pytest.fixture(scope="module")
def frames() -> list[Frame]:
    import cv2

    if not (DATA / "image_2" / "000000.png").exists():
        pytest.skip(f"real KITTI samples not found at {DATA} (see ../shared/data/README)")
    out = []
    for i in range(2):
        img = cv2.imread(str(DATA / "image_2" / f"{i:06d}.png"))[:, :, ::-1].copy()
        out.append(Frame(image=img, K=_read_K(DATA / "calib" / f"{i:06d}.txt"), key=("kitti_object", i)))
    return out


def build_tiny_grounding_dino(folder: Path, seed: int = 0) -> None:
    """A randomly initialised GroundingDINO (Swin 4-stage, 1-layer BERT, 10 queries) + its processor."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "vocab.txt").write_text("\n".join(VOCAB) + "\n")
    tok = transformers.BertTokenizer(str(folder / "vocab.txt"))
    backbone = transformers.SwinConfig(image_size=64, patch_size=4, embed_dim=8, depths=[1, 1, 1, 1],
                                       num_heads=[1, 1, 1, 1], window_size=4,
                                       out_features=["stage2", "stage3", "stage4"], out_indices=[2, 3, 4])
    text = transformers.BertConfig(vocab_size=len(VOCAB), hidden_size=32, num_hidden_layers=1,
                                   num_attention_heads=2, intermediate_size=16, max_position_embeddings=64)
    # d_model 32: GroupNorm(32, d_model) in the input projection; 2 decoder layers: tied box heads
    cfg = transformers.GroundingDinoConfig(
        backbone_config=backbone, text_config=text, d_model=32, encoder_layers=1, decoder_layers=2,
        encoder_ffn_dim=16, decoder_ffn_dim=16, encoder_attention_heads=2, decoder_attention_heads=2,
        num_queries=10, max_text_len=32, encoder_n_points=1, decoder_n_points=1)
    torch.manual_seed(seed)
    transformers.GroundingDinoForObjectDetection(cfg).eval().save_pretrained(str(folder))
    ip = transformers.GroundingDinoImageProcessor(size={"shortest_edge": 64, "longest_edge": 128})
    transformers.GroundingDinoProcessor(image_processor=ip, tokenizer=tok).save_pretrained(str(folder))


def build_tiny_sam(folder: Path, seed: int = 0) -> None:
    """A randomly initialised SAM (2-layer ViT on 64 px) + its processor."""
    vc = transformers.SamVisionConfig(hidden_size=16, output_channels=16, num_hidden_layers=2, num_attention_heads=2,
                                      image_size=64, patch_size=8, window_size=4, global_attn_indexes=[1],
                                      mlp_dim=32, num_pos_feats=8)
    pc = transformers.SamPromptEncoderConfig(hidden_size=16, image_size=64, patch_size=8, mask_input_channels=4)
    mc = transformers.SamMaskDecoderConfig(hidden_size=16, mlp_dim=32, num_hidden_layers=2, num_attention_heads=2,
                                           iou_head_hidden_dim=16)
    torch.manual_seed(seed)
    transformers.SamModel(transformers.SamConfig(vision_config=vc, prompt_encoder_config=pc,
                                                 mask_decoder_config=mc)).eval().save_pretrained(str(folder))
    ip = transformers.SamImageProcessor(size={"longest_edge": 64}, pad_size={"height": 64, "width": 64},
                                        mask_size={"longest_edge": 16}, mask_pad_size={"height": 16, "width": 16})
    transformers.SamProcessor(image_processor=ip).save_pretrained(str(folder))


def build_tiny_depth_anything(folder: Path, metric: bool = True, seed: int = 0) -> None:
    """A randomly initialised Depth Anything (4-layer DINOv2 on 56 px), metric (max 80 m) or relative."""
    bb = transformers.Dinov2Config(image_size=28, patch_size=14, hidden_size=16, num_hidden_layers=4,
                                   num_attention_heads=2, intermediate_size=16,
                                   out_features=["stage1", "stage2", "stage3", "stage4"], reshape_hidden_states=False)
    cfg = transformers.DepthAnythingConfig(backbone_config=bb, reassemble_hidden_size=16,
                                           neck_hidden_sizes=[8, 8, 16, 16], fusion_hidden_size=8,
                                           head_hidden_size=8, depth_estimation_type="metric" if metric else "relative",
                                           max_depth=80 if metric else 1)
    torch.manual_seed(seed)
    model = transformers.DepthAnythingForDepthEstimation(cfg).eval()
    with torch.no_grad():  # the default init (std 0.02) gives a constant 40 m map; this one varies per pixel
        for p in model.head.parameters():
            p.normal_(0.0, 0.5)
    model.save_pretrained(str(folder))
    transformers.DPTImageProcessor(size={"height": 56, "width": 56}, keep_aspect_ratio=True,
                                   ensure_multiple_of=14).save_pretrained(str(folder))


@pytest.fixture(scope="module")
def weights(tmp_path_factory) -> Path:
    if transformers is None:
        pytest.skip("pip install transformers")
    root = tmp_path_factory.mktemp("weights")
    build_tiny_grounding_dino(root / "grounding-dino")
    build_tiny_sam(root / "sam")
    build_tiny_depth_anything(root / "depth")
    return root


@pytest.fixture(scope="module")
def gsam(weights):
    from plot_train.perception.grounded_sam import GroundedSam

    return GroundedSam.from_weights(weights, device="cpu")


def with_settings(seg, **changes):
    """A copy of a loaded GroundedSam sharing its models, with other thresholds (no reload)."""
    import copy

    out = copy.copy(seg)
    for k, v in changes.items():
        setattr(out, k, v)
    return out


@pytest.fixture(scope="module")
def ref0(weights, frames) -> dict:
    return reference_detections(weights, frames[0], "car. pedestrian.")


def reference_detections(weights: Path, frame: Frame, text: str) -> dict:
    """Direct transformers call: per-query max token probability, per-phrase probability, boxes (px)."""
    proc = transformers.AutoProcessor.from_pretrained(str(weights / "grounding-dino"))
    model = transformers.GroundingDinoForObjectDetection.from_pretrained(str(weights / "grounding-dino")).eval()
    inputs = proc(images=frame.image, text=text, return_tensors="pt")
    with torch.no_grad():
        out = model(**inputs)
    probs = torch.sigmoid(out.logits[0]).numpy()
    ids = inputs["input_ids"][0].tolist()
    # phrase token positions by hand: [CLS] car . pedestrian . [SEP]
    dot = proc.tokenizer.convert_tokens_to_ids(".")
    spans, cur = [], []
    for pos, tok in enumerate(ids[1:-1], start=1):
        if tok == dot:
            spans.append(cur)
            cur = []
        else:
            cur.append(pos)
    phrase = np.stack([probs[:, s].max(axis=1) for s in spans], axis=1)
    cx, cy, w, h = out.pred_boxes[0].numpy().T
    H, W = frame.image.shape[:2]
    boxes = np.stack([(cx - w / 2) * W, (cy - h / 2) * H, (cx + w / 2) * W, (cy + h / 2) * H], axis=1)
    boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, W)
    boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, H)
    return {"score": probs.max(axis=1), "phrase": phrase, "boxes": boxes}


# --------------------------------------------------------------------------- Grounded-SAM
@pytest.mark.realdata
def test_grounded_sam_segment_shapes_types(gsam, frames):
    frame = frames[0]
    H, W = frame.image.shape[:2]
    inst = gsam.segment(frame, ["Car", "Pedestrian"])
    assert isinstance(inst, Instances)
    assert len(inst) > 0, "the tiny model scores ~0.3-1.0; some queries must pass box threshold 0.3"
    assert inst.masks.shape == (len(inst), H, W) and inst.masks.dtype == bool
    assert inst.scores.dtype == np.float32 and inst.boxes.dtype == np.float32 and inst.boxes.shape == (len(inst), 4)
    assert len(inst.classes) == len(inst.scores) == len(inst.source) == len(inst)
    assert set(inst.classes) <= {"Car", "Pedestrian"}
    assert (inst.scores > 0.3).all() and (inst.scores <= 1).all()
    assert np.all(np.diff(inst.scores) <= 0), "instances come by decreasing score"
    for m, (x0, y0, x1, y1) in zip(inst.masks, inst.boxes):
        assert m.any()
        vs, us = np.nonzero(m)  # masks are clipped to their box
        assert us.min() >= math.floor(x0) and us.max() < math.ceil(x1)
        assert vs.min() >= math.floor(y0) and vs.max() < math.ceil(y1)
    assert gsam.identity()["box_threshold"] == 0.3 and gsam.identity()["text_threshold"] == 0.25


@pytest.mark.realdata
@pytest.mark.parametrize("box_threshold", [0.0, 0.5, 1.0])
def test_grounded_sam_box_threshold_matches_reference(gsam, ref0, frames, box_threshold):
    seg = with_settings(gsam, box_threshold=box_threshold, text_threshold=0.0, nms_iou=None)
    boxes, scores, classes = seg.detect(frames[0], ["Car", "Pedestrian"])
    ref = ref0
    wide = (ref["boxes"][:, 2] - ref["boxes"][:, 0] >= 1) & (ref["boxes"][:, 3] - ref["boxes"][:, 1] >= 1)
    keep = (ref["score"] > box_threshold) & wide
    np.testing.assert_allclose(np.sort(scores)[::-1], np.sort(ref["score"][keep])[::-1], atol=1e-5)
    if box_threshold == 1.0:
        assert len(scores) == 0  # rejects everything
    if box_threshold == 0.0:
        assert len(scores) == int(wide.sum())  # accepts every (non-degenerate) query
    # each kept box is the reference box of the query with that score, and its class is the best phrase
    for b, s, c in zip(boxes, scores, classes):
        q = int(np.argmin(np.abs(ref["score"] - s)))
        np.testing.assert_allclose(b, ref["boxes"][q], atol=0.05)
        assert c == ["Car", "Pedestrian"][int(np.argmax(ref["phrase"][q]))]


@pytest.mark.realdata
@pytest.mark.parametrize("text_threshold", [0.25, 1.0])
def test_grounded_sam_text_threshold_matches_reference(gsam, ref0, frames, text_threshold):
    seg = with_settings(gsam, box_threshold=0.0, text_threshold=text_threshold, nms_iou=None)
    _, scores, _ = seg.detect(frames[0], ["Car", "Pedestrian"])
    ref = ref0
    wide = (ref["boxes"][:, 2] - ref["boxes"][:, 0] >= 1) & (ref["boxes"][:, 3] - ref["boxes"][:, 1] >= 1)
    expected = wide & (ref["phrase"].max(axis=1) > text_threshold)
    assert len(scores) == int(expected.sum())
    if text_threshold == 1.0:
        assert len(scores) == 0


@pytest.mark.realdata
def test_grounded_sam_prompt_restricts_classes_and_nms(frames, gsam):
    only_cars = gsam.segment(frames[1], ["Car"])
    assert set(only_cars.classes) <= {"Car"}
    both = with_settings(gsam, class_phrases={"Car": ["car", "vehicle"]}).segment(frames[1], ["Car"])
    assert set(both.classes) <= {"Car"}  # boxes that best match "vehicle" are Cars too
    from plot_train.perception.grounded_sam import GroundedSam

    with pytest.raises(ValueError, match="map to no class"):
        gsam.segment(frames[1], ["Car", "tree"])
    with pytest.raises(ValueError, match="class_map maps to 'Pedestrian'"):
        GroundedSam(detector_path=gsam.detector_path, sam_path=gsam.sam_path, class_phrases={"Car": ["person"]})
    loose = with_settings(gsam, nms_iou=None)
    strict = with_settings(gsam, nms_iou=0.01)
    b_loose, _, c_loose = loose.detect(frames[1])
    b_strict, _, c_strict = strict.detect(frames[1])
    assert len(b_strict) <= len(b_loose)
    from torchvision.ops import box_iou

    for cls in set(c_strict):  # after NMS no two same-class boxes overlap more than the NMS IoU
        bb = torch.from_numpy(b_strict[[i for i, c in enumerate(c_strict) if c == cls]])
        iou = box_iou(bb, bb).numpy()
        assert (iou[~np.eye(len(bb), dtype=bool)] <= 0.01 + 1e-6).all()


def test_prompt_phrases_and_class_map():
    from plot_train.perception.grounded_sam import (
        DEFAULT_CLASS_MAP,
        phrase_class,
        prompt_phrases,
        split_prompt,
    )

    assert split_prompt("car. pedestrian.") == ["car", "pedestrian"]
    assert prompt_phrases(["Car", "Pedestrian"], DEFAULT_CLASS_MAP) == ["car", "pedestrian"]
    assert prompt_phrases([], DEFAULT_CLASS_MAP) == ["car", "pedestrian"]  # the default prompt
    assert prompt_phrases(["Cyclist", "person. vehicle."], DEFAULT_CLASS_MAP) == ["cyclist", "person", "vehicle"]
    assert phrase_class("vehicle", DEFAULT_CLASS_MAP) == "Car"
    assert phrase_class("a person", DEFAULT_CLASS_MAP) == "Pedestrian"
    assert phrase_class("cyclist", DEFAULT_CLASS_MAP) == "Cyclist"
    assert phrase_class("tree", DEFAULT_CLASS_MAP) is None
    # the paper's driving prompt: Car/Vehicle and Pedestrian
    assert prompt_phrases(["Car", "Pedestrian"], DEFAULT_CLASS_MAP,
                          class_phrases={"Car": ["car", "vehicle"]}) == ["car", "vehicle", "pedestrian"]


@pytest.mark.realdata
def test_sam_masks_clipped_to_boxes(gsam, frames):
    boxes = np.array([[100.0, 150.0, 300.0, 300.0], [600.0, 170.0, 700.0, 250.0]], np.float32)
    clipped = gsam.masks_from_boxes(frames[0], boxes)
    raw = with_settings(gsam, clip_masks_to_box=False).masks_from_boxes(frames[0], boxes)
    assert clipped.shape == raw.shape == (2, *frames[0].image.shape[:2]) and clipped.dtype == bool
    inside = np.zeros_like(raw)
    for k, (x0, y0, x1, y1) in enumerate(boxes.astype(int)):
        inside[k, y0:y1, x0:x1] = True
    np.testing.assert_array_equal(clipped, raw & inside)
    assert (raw & ~inside).any(), "a random SAM leaks outside its box; clipping is what removes it"


# --------------------------------------------------------------------------- transformers depth
@pytest.mark.realdata
def test_hf_depth_metric_output_matches_reference(weights, frames):
    from plot_train.perception.depth_models import HFDepth

    est = HFDepth.from_weights(weights, device="cpu")
    frame = frames[0]
    H, W = frame.image.shape[:2]
    pred = est.estimate(frame)
    assert isinstance(pred, DepthPrediction) and pred.K is None
    assert pred.depth.shape == (H, W) and pred.depth.dtype == np.float32
    assert np.isfinite(pred.depth).all() and (pred.depth >= 0).all() and pred.depth.max() <= 80.0
    assert pred.depth.std() > 0.5  # metres: a real per-pixel map, not a constant
    # reference: the model called directly, its processor's resize to the frame size
    proc = transformers.AutoImageProcessor.from_pretrained(str(weights / "depth"))
    model = transformers.AutoModelForDepthEstimation.from_pretrained(str(weights / "depth")).eval()
    with torch.no_grad():
        out = model(**proc(images=frame.image, return_tensors="pt"))
    ref = proc.post_process_depth_estimation(out, target_sizes=[(H, W)])[0]["predicted_depth"].numpy()
    np.testing.assert_allclose(pred.depth, np.where(ref > 0, ref, 0), rtol=1e-5, atol=1e-4)
    # max_depth turns farther pixels invalid (0), leaves the rest
    cap = float(np.median(ref))
    capped = HFDepth.from_weights(weights, device="cpu", max_depth=cap).estimate(frame).depth
    np.testing.assert_array_equal(capped, np.where(pred.depth <= cap, pred.depth, 0))
    with pytest.raises(ValueError, match="unidepth"):
        est.estimate(frame, estimate_intrinsics=True)


@needs_transformers
def test_hf_depth_refuses_relative_model(tmp_path):
    from plot_train.perception.depth_models import HFDepth

    build_tiny_depth_anything(tmp_path / "depth", metric=False)
    with pytest.raises(BackendUnavailable, match="relative depth.*assume_metric"):
        HFDepth.from_weights(tmp_path, device="cpu")
    assert HFDepth.from_weights(tmp_path, device="cpu", assume_metric=True).model_type == "depth_anything"


# --------------------------------------------------------------------------- missing weights / packages
@needs_transformers
def test_missing_weights_name_the_path(tmp_path):
    from plot_train.perception.depth_models import HFDepth
    from plot_train.perception.grounded_sam import GroundedSam

    with pytest.raises(BackendUnavailable, match="--weights DIR with DIR/grounding-dino"):
        GroundedSam.from_weights(None)
    with pytest.raises(BackendUnavailable, match=f"{tmp_path / 'grounding-dino'}"):
        GroundedSam.from_weights(tmp_path)
    (tmp_path / "grounding-dino").mkdir()
    with pytest.raises(BackendUnavailable, match="has no config.json"):
        GroundedSam.from_weights(tmp_path)
    with pytest.raises(BackendUnavailable, match=r"depth.*DIR/depth"):
        HFDepth.from_weights(tmp_path)


def test_missing_package_names_the_install(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "transformers", None)  # import transformers -> ImportError
    with pytest.raises(BackendUnavailable, match="pip install 'transformers"):
        from plot_train.perception.grounded_sam import GroundedSam

        GroundedSam.from_weights(tmp_path)
    for mod in ("unidepth", "unidepth.models", "moge", "moge.model", "moge.model.v2", "cotracker",
                "cotracker.predictor", "nets", "nets.alltracker"):
        monkeypatch.setitem(sys.modules, mod, None)
    from plot_train.perception.depth_models import MoGeDepth, UniDepth
    from plot_train.perception.point_trackers import AllTracker, CoTracker3

    with pytest.raises(BackendUnavailable, match="pip install git\\+https://github.com/lpiccinelli-eth/UniDepth"):
        UniDepth.from_weights(tmp_path)
    with pytest.raises(BackendUnavailable, match="pip install git\\+https://github.com/microsoft/MoGe"):
        MoGeDepth.from_weights(tmp_path)
    with pytest.raises(BackendUnavailable, match="pip install git\\+https://github.com/facebookresearch/co-tracker"):
        CoTracker3.from_weights(tmp_path)
    (tmp_path / "alltracker.pth").write_bytes(b"")
    with pytest.raises(BackendUnavailable, match="git clone https://github.com/aharley/alltracker"):
        AllTracker.from_weights(tmp_path)
    with pytest.raises(BackendUnavailable, match="not a clone of aharley/alltracker"):
        AllTracker.from_weights(tmp_path, repo=tmp_path)


def test_require_package_error_is_one_clear_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "some_missing_pkg", None)
    with pytest.raises(BackendUnavailable) as info:
        require_package("some_missing_pkg.sub", "demo-backend", "pip install some-missing-pkg")
    msg = str(info.value)
    assert "demo-backend" in msg and "some_missing_pkg" in msg and "pip install some-missing-pkg" in msg


# --------------------------------------------------------------------------- UniDepth / MoGe glue
def _frame(h=60, w=100, fx=80.0) -> Frame:
    rng = np.random.default_rng(0)
    K = np.array([[fx, 0, w / 2], [0, fx, h / 2], [0, 0, 1.0]])
    return Frame(image=rng.integers(0, 255, (h, w, 3), dtype=np.uint8), K=K, key=("s", 0))


def test_unidepth_adapter_call_path(monkeypatch, tmp_path):
    """Stand-in UniDepthV2: depth = fx / 10 metres everywhere (from the camera it is given)."""
    calls = {}

    class FakeUniDepthV2(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.w = torch.nn.Parameter(torch.zeros(1))

        @classmethod
        def from_pretrained(cls, path):
            calls["path"] = path
            return cls()

        def infer(self, rgb, camera=None):
            calls["rgb"] = (tuple(rgb.shape), rgb.dtype)
            H, W = rgb.shape[-2:]
            fx = 50.0 if camera is None else float(camera[0, 0])
            K = torch.tensor([[[50.0, 0, W / 2], [0, 50.0, H / 2], [0, 0, 1]]])
            depth = torch.full((1, 1, H, W), fx / 10.0)
            depth[..., 0, 0] = float("nan")  # invalid pixels must come out 0
            return {"depth": depth, "intrinsics": K, "points": None}

    mod = types.ModuleType("unidepth.models")
    mod.UniDepthV2 = FakeUniDepthV2
    monkeypatch.setitem(sys.modules, "unidepth", types.ModuleType("unidepth"))
    monkeypatch.setitem(sys.modules, "unidepth.models", mod)
    from plot_train.perception.depth_models import UniDepth

    with pytest.raises(BackendUnavailable, match="DIR/unidepth"):
        UniDepth.from_weights(tmp_path)
    (tmp_path / "unidepth").mkdir()
    (tmp_path / "unidepth" / "config.json").write_text("{}")
    est = UniDepth.from_weights(tmp_path, device="cpu")
    assert calls["path"] == str(tmp_path / "unidepth")
    frame = _frame()
    pred = est.estimate(frame)
    assert calls["rgb"] == ((3, 60, 100), torch.uint8)  # (3, H, W) uint8: the model normalises itself
    assert pred.K is None and pred.depth.dtype == np.float32 and pred.depth.shape == (60, 100)
    assert pred.depth[0, 0] == 0 and np.allclose(pred.depth.ravel()[1:], 8.0)  # fx 80 given -> 8 m
    pred = est.estimate(frame, estimate_intrinsics=True)
    np.testing.assert_allclose(pred.K, [[50, 0, 50], [0, 50, 30], [0, 0, 1]])
    assert np.allclose(pred.depth.ravel()[1:], 5.0)
    from plot_train.perception.depth_models import HFDepth, estimate_sequence_intrinsics

    K = estimate_sequence_intrinsics(est, [frame] * 7, max_frames=3)
    np.testing.assert_allclose(K, [[50, 0, 50], [0, 50, 30], [0, 0, 1]])
    with pytest.raises(ValueError, match="cannot estimate intrinsics"):
        estimate_sequence_intrinsics(HFDepth.__new__(HFDepth), [frame])


def test_moge_adapter_call_path(monkeypatch, tmp_path):
    """Stand-in MoGe-2: normalised K, inf / masked pixels, fov_x in degrees from the frame's K."""
    calls = {}

    class FakeMoGe(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.w = torch.nn.Parameter(torch.zeros(1))

        @classmethod
        def from_pretrained(cls, path):
            calls["path"] = path
            return cls()

        def infer(self, image, fov_x=None, resolution_level=9, num_tokens=None, apply_mask=True,
                  force_projection=True, use_fp16=True):
            calls["image"] = (tuple(image.shape), float(image.max()))
            calls["fov_x"] = fov_x
            H, W = image.shape[-2:]
            depth = torch.full((H, W), 12.0)
            depth[0, :] = float("inf")
            mask = torch.ones(H, W, dtype=torch.bool)
            mask[:, 0] = False
            Kn = torch.tensor([[0.5, 0, 0.5], [0, 0.8, 0.5], [0, 0, 1]])  # fx/W, fy/H, cx/W, cy/H
            return {"depth": depth, "mask": mask, "intrinsics": Kn, "points": None}

    v2 = types.ModuleType("moge.model.v2")
    v2.MoGeModel = FakeMoGe
    for name in ("moge", "moge.model"):
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
    monkeypatch.setitem(sys.modules, "moge.model.v2", v2)
    from plot_train.perception.depth_models import MoGeDepth, normalised_to_pixel_K

    with pytest.raises(BackendUnavailable, match="moge/model.pt"):
        MoGeDepth.from_weights(tmp_path)
    (tmp_path / "moge").mkdir()
    (tmp_path / "moge" / "model.pt").write_bytes(b"x")
    est = MoGeDepth.from_weights(tmp_path, device="cpu")
    frame = _frame(fx=80.0)
    pred = est.estimate(frame)
    assert calls["image"][0] == (3, 60, 100) and calls["image"][1] <= 1.0  # float in [0, 1]
    assert calls["fov_x"] == pytest.approx(math.degrees(2 * math.atan(100 / 160)))
    assert pred.K is None and pred.depth.dtype == np.float32
    assert (pred.depth[0] == 0).all() and (pred.depth[:, 0] == 0).all()  # inf and masked -> 0
    assert np.allclose(pred.depth[1:, 1:], 12.0)
    pred = est.estimate(frame, estimate_intrinsics=True)
    assert calls["fov_x"] is None
    np.testing.assert_allclose(pred.K, [[50, 0, 50], [0, 48, 30], [0, 0, 1]])
    np.testing.assert_allclose(normalised_to_pixel_K(np.eye(3), 10, 20), np.diag([10, 20, 1]))


# --------------------------------------------------------------------------- point trackers
def _shifted_video(frames_: list[Frame] | None, shifts: np.ndarray) -> list[Frame]:
    """Frames of one real image translated by integer (dx, dy) per frame (ground-truth motion)."""
    if frames_:
        base = frames_[0].image[100:260, 300:560]
    else:
        base = (np.random.default_rng(1).random((160, 260, 3)) * 255).astype(np.uint8)
    out = []
    for t, (dx, dy) in enumerate(shifts):
        out.append(Frame(image=np.roll(base, (int(dy), int(dx)), axis=(0, 1)).copy(), K=np.eye(3), key=("v", t)))
    return out


def _phase_shift(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(dx, dy) with b(x) = a(x - d), by phase correlation (a real estimate, not the truth)."""
    import cv2

    ga = a.astype(np.float32).mean(axis=2)
    gb = b.astype(np.float32).mean(axis=2)
    (dx, dy), _ = cv2.phaseCorrelate(ga, gb)
    return np.array([dx, dy])


class FakeCoTrackerPredictor(torch.nn.Module):
    """CoTrackerPredictor stand-in: global translation by phase correlation; visible while inside."""

    instances: list = []

    def __init__(self, checkpoint=None, offline=True, window_len=60, v2=False):
        super().__init__()
        self.kwargs = {"checkpoint": checkpoint, "offline": offline, "window_len": window_len}
        self.calls: list[tuple] = []
        FakeCoTrackerPredictor.instances.append(self)

    def forward(self, video, queries=None, backward_tracking=False):
        B, T, C, H, W = video.shape
        self.calls.append((T, queries.shape[1]))
        vid = video[0].permute(0, 2, 3, 1).numpy()
        out = torch.zeros(1, T, queries.shape[1], 2)
        vis = torch.zeros(1, T, queries.shape[1], dtype=torch.bool)
        for i, (t, x, y) in enumerate(queries[0].numpy()):
            for s in range(T):
                d = _phase_shift(vid[int(t)], vid[s])
                out[0, s, i] = torch.tensor([x + d[0], y + d[1]])
                vis[0, s, i] = bool(0 <= x + d[0] < W and 0 <= y + d[1] < H)
        return out, vis


def _install_fake_cotracker(monkeypatch):
    mod = types.ModuleType("cotracker.predictor")
    mod.CoTrackerPredictor = FakeCoTrackerPredictor
    monkeypatch.setitem(sys.modules, "cotracker", types.ModuleType("cotracker"))
    monkeypatch.setitem(sys.modules, "cotracker.predictor", mod)


def test_segments_share_one_frame():
    from plot_train.perception.point_trackers import segments

    assert segments(10, None) == [(0, 10)]
    assert segments(10, 4) == [(0, 4), (3, 7), (6, 10)]
    assert segments(4, 4) == [(0, 4)]
    assert segments(5, 4) == [(0, 4), (3, 5)]


def test_cotracker_adapter_chunked_matches_truth(monkeypatch, tmp_path, request):
    frames_ = request.getfixturevalue("frames") if (DATA / "image_2" / "000000.png").exists() else None
    _install_fake_cotracker(monkeypatch)
    from plot_train.perception.point_trackers import CoTracker3

    with pytest.raises(BackendUnavailable, match="cotracker3.pth"):
        CoTracker3.from_weights(tmp_path)
    (tmp_path / "cotracker3.pth").write_bytes(b"x")
    T = 9
    shifts = np.stack([np.arange(T) * 3, -np.arange(T)], axis=1)  # 3 px right, 1 px up per frame
    video = _shifted_video(frames_, shifts)
    # the last point leaves through the right edge (x = 250 + 3 t >= 260 from t = 4)
    queries = np.array([[0, 50.0, 60.0], [4, 120.0, 80.0], [8, 200.0, 100.0], [3, 10.0, 10.0], [0, 250.0, 60.0]])
    whole = CoTracker3.from_weights(tmp_path, device="cpu").track(video, queries)
    chunked = CoTracker3.from_weights(tmp_path, device="cpu", max_frames=4, max_points=2).track(video, queries)
    fake = FakeCoTrackerPredictor.instances[-1]
    assert fake.kwargs == {"checkpoint": str(tmp_path / "cotracker3.pth"), "offline": True, "window_len": 60}
    assert max(t for t, _ in fake.calls) <= 4 and max(n for _, n in fake.calls) <= 2
    for tr in (whole, chunked):
        assert isinstance(tr, Tracks) and tr.tracks.shape == (T, 5, 2) and tr.visibility.shape == (T, 5)
        assert tr.tracks.dtype == np.float32 and tr.visibility.dtype == bool
        truth = queries[None, :, 1:] + (shifts[:, None, :] - shifts[queries[:, 0].astype(int)][None])
        H, W = video[0].image.shape[:2]
        inside = (truth[..., 0] >= 0) & (truth[..., 0] < W) & (truth[..., 1] >= 0) & (truth[..., 1] < H)
        np.testing.assert_allclose(tr.tracks[inside], truth[inside], atol=0.5)
        for i, (t, x, y) in enumerate(queries):
            assert tr.visibility[int(t), i] and np.allclose(tr.tracks[int(t), i], [x, y])
        np.testing.assert_array_equal(tr.visibility[:, 4], np.arange(T) < 4)
        assert tr.visibility[:, :4].all()
    np.testing.assert_array_equal(whole.visibility, chunked.visibility)
    empty = CoTracker3.from_weights(tmp_path, device="cpu").track(video, np.zeros((0, 3)))
    assert empty.tracks.shape == (T, 0, 2)
    with pytest.raises(ValueError, match="query frame indices"):
        CoTracker3.from_weights(tmp_path, device="cpu").track(video, np.array([[T, 1.0, 1.0]]))


def test_chunked_lost_point_stays_invisible():
    """A point invisible on a segment's shared frame is not re-queried there (conservative chaining)."""
    from plot_train.perception.point_trackers import track_in_chunks

    def run(start, end, q):  # moves +10 px / frame; invisible at absolute frames 3 and 4 only
        t = np.arange(start, end)[:, None]
        t0 = start + q[:, 0][None]
        tracks = np.stack([q[None, :, 1] + 10 * (t - t0), np.repeat(q[None, :, 2], len(t), 0)], axis=-1)
        vis = ~np.isin(t, [3, 4]) | (t == t0)
        return tracks.astype(np.float32), np.broadcast_to(vis, tracks.shape[:2]).copy()

    q = np.array([[0, 0.0, 5.0]])
    tr, vis = track_in_chunks(9, q, run, max_frames=4)  # segments (0,4) (3,7) (6,9); frame 3 shared
    assert vis[:3, 0].all() and not vis[3:, 0].any()
    np.testing.assert_allclose(tr[:4, 0, 0], [0, 10, 20, 30])
    assert np.isfinite(tr).all()
    tr1, vis1 = track_in_chunks(9, q, run, max_frames=None)  # one segment: it reappears at frame 5
    assert vis1[5:, 0].all() and not vis1[3:5, 0].any()


def test_alltracker_adapter_call_path(monkeypatch, tmp_path, request):
    """Stand-in nets.alltracker.Net: dense flow = phase-correlation translation from frame 0."""

    class FakeNet(torch.nn.Module):
        calls: list = []

        def __init__(self, window_len, use_basicencoder=False, no_split=False):
            super().__init__()
            self.window_len = window_len
            self.conv = torch.nn.Conv2d(3, 2, 1)

        def forward_sliding(self, rgbs, iters=4, sw=None, is_training=False):
            FakeNet.calls.append((tuple(rgbs.shape), iters, is_training))
            B, T, C, H, W = rgbs.shape
            vid = rgbs[0].permute(0, 2, 3, 1).numpy()
            flows = torch.zeros(B, T, 2, H, W)
            for s in range(T):
                d = _phase_shift(vid[0], vid[s])
                flows[0, s, 0], flows[0, s, 1] = float(d[0]), float(d[1])
            visconf = torch.ones(B, T, 2, H, W)
            return flows, visconf, None, None

    nets = types.ModuleType("nets")
    mod = types.ModuleType("nets.alltracker")
    mod.Net = FakeNet
    monkeypatch.setitem(sys.modules, "nets", nets)
    monkeypatch.setitem(sys.modules, "nets.alltracker", mod)
    torch.save({"model": FakeNet(16).state_dict()}, tmp_path / "alltracker.pth")
    from plot_train.perception.point_trackers import AllTracker

    trk = AllTracker.from_weights(tmp_path, device="cpu", image_size=256)
    T = 6
    shifts = np.stack([np.arange(T) * 4, np.arange(T) * 2], axis=1)
    frames_ = request.getfixturevalue("frames") if (DATA / "image_2" / "000000.png").exists() else None
    video = _shifted_video(frames_, shifts)  # 160 x 260 -> model size 152 x 256 (multiples of 8)
    assert trk.model_size(160, 260) == (152, 256)
    queries = np.array([[0, 40.0, 50.0], [3, 100.0, 70.0], [5, 200.0, 120.0]])
    tr = trk.track(video, queries)
    assert tr.tracks.shape == (T, 3, 2) and tr.visibility.all()
    truth = queries[None, :, 1:] + (shifts[:, None, :] - shifts[queries[:, 0].astype(int)][None])
    # phase correlation at the model's (rescaled, non-integer-shift) resolution: within 1 px
    np.testing.assert_allclose(tr.tracks, truth, atol=1.0)
    shapes = [c[0] for c in FakeNet.calls]
    assert all(s[-2:] == (152, 256) for s in shapes) and all(c[1] == 4 and c[2] is False for c in FakeNet.calls)
    # one forward pass per query frame < T-1, one backward pass per query frame > 0
    assert sorted(s[1] for s in shapes) == sorted([6, 3, 4, 6])
    bad = tmp_path / "bad.pth"
    torch.save({"model": {"nope": torch.zeros(1)}}, bad)
    with pytest.raises(RuntimeError):
        AllTracker(checkpoint=bad, device="cpu")
