"""Grounded-SAM segmenter through Hugging Face transformers: GroundingDINO boxes -> SAM masks.

Stage 1, GroundingDINO (``AutoProcessor`` + ``GroundingDinoForObjectDetection``): the text prompt
(default ``"car. pedestrian."``, phrases separated by dots as GroundingDINO expects) and the image
give per-query boxes and per-token probabilities. ``processor.post_process_grounded_object_detection``
keeps queries whose best token probability exceeds the box threshold (0.3, the paper's appendix)
and turns the boxes into pixels. A kept query's phrase is the prompt phrase with the highest
token probability; it must exceed the text threshold (0.25, the paper's appendix), else the box
is dropped. The phrase maps to a KITTI class (car/vehicle -> Car, pedestrian/person ->
Pedestrian, cyclist -> Cyclist; ``class_map`` changes it); phrases with no class are dropped.
Class-wise NMS removes GroundingDINO's duplicate queries.

Stage 2, SAM (``SamModel`` + ``SamProcessor``): each kept box is the prompt of one mask
(single-mask output); the image embedding is computed once per frame and boxes go through the
mask decoder in batches. Masks are clipped to their box (SAM can leak onto a neighbouring car,
and PLOT lifts every mask pixel to 3D); a box whose mask comes out empty is dropped.

Weights: ``DIR/grounding-dino/`` and ``DIR/sam/``, folders as written by ``save_pretrained``
(``GroundedSam.weights``; ``plot-train label --list-backends``). Nothing is downloaded.
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from plot_train.data.frames import Frame
from plot_train.perception.protocols import Instances
from plot_train.perception.registry import SEGMENTERS
from plot_train.perception.weights import (
    BackendUnavailable,
    FromWeights,
    WeightSpec,
    fingerprint,
    require_package,
    resolve_device,
)

DEFAULT_PROMPT = "car. pedestrian."
# phrase word -> KITTI class; the first phrase naming a class is the one used to prompt for it
DEFAULT_CLASS_MAP: dict[str, str] = {
    "car": "Car",
    "vehicle": "Car",
    "pedestrian": "Pedestrian",
    "person": "Pedestrian",
    "cyclist": "Cyclist",
}
INSTALL = "pip install 'transformers>=4.40' (GroundingDINO and SAM are in transformers)"


def split_prompt(text: str) -> list[str]:
    """``"car. pedestrian."`` -> ``["car", "pedestrian"]`` (GroundingDINO separates phrases by dots)."""
    return [p.strip().lower() for p in text.split(".") if p.strip()]


def prompt_phrases(prompts: Sequence[str] | str | None, class_map: Mapping[str, str],
                   default: str = DEFAULT_PROMPT,
                   class_phrases: Mapping[str, Sequence[str]] | None = None) -> list[str]:
    """Text phrases for ``prompts``: a KITTI class name (``"Car"``) becomes its ``class_phrases``
    entry (e.g. ``["car", "vehicle"]``, the paper's driving prompt) or, without one, the first
    phrase of ``class_map`` that maps to it (``"car"``); any other string is taken as text (dots
    split it); empty -> ``default``. Duplicates are dropped, order kept."""
    if prompts is None or (not isinstance(prompts, str) and len(prompts) == 0):
        return split_prompt(default)
    if isinstance(prompts, str):
        prompts = [prompts]
    by_class: dict[str, list[str]] = {}
    for phrase, cls in class_map.items():
        by_class.setdefault(cls, [phrase])
    for cls, phrases in dict(class_phrases or {}).items():
        by_class[cls] = [str(p).strip().lower() for p in phrases]
    out: list[str] = []
    for p in prompts:
        for phrase in (by_class[p] if p in by_class else split_prompt(p)):
            if phrase not in out:
                out.append(phrase)
    return out


def phrase_class(phrase: str, class_map: Mapping[str, str]) -> str | None:
    """The KITTI class a phrase names: the whole phrase, else its first word found in ``class_map``."""
    phrase = phrase.strip().lower()
    if phrase in class_map:
        return class_map[phrase]
    for word in re.findall(r"[a-z]+", phrase):
        if word in class_map:
            return class_map[word]
    return None


def phrase_token_spans(input_ids: Sequence[int], dot_id: int, special_ids: set[int]) -> list[list[int]]:
    """Token positions of each dot-separated phrase in a tokenised prompt (special tokens skipped)."""
    spans: list[list[int]] = []
    current: list[int] = []
    for pos, tok in enumerate(input_ids):
        if tok in special_ids:
            continue
        if tok == dot_id:
            if current:
                spans.append(current)
            current = []
        else:
            current.append(pos)
    if current:
        spans.append(current)
    return spans


@SEGMENTERS.register
class GroundedSam(FromWeights):
    """Segmenter: GroundingDINO + SAM from local Hugging Face folders (see module docstring).

    ``box_threshold`` / ``text_threshold``: the paper's 0.3 / 0.25. ``class_map``: phrase word ->
    KITTI class; ``class_phrases``: class -> the phrases that prompt for it (``{"Car": ["car",
    "vehicle"]}``), each of which ``class_map`` must map back to that class. ``nms_iou``: class-wise NMS
    IoU (None disables). ``max_detections``: highest-scoring boxes kept per frame.
    ``device``: ``auto`` | ``cpu`` | ``cuda``. ``sam_batch``: boxes per SAM decoder call.
    """

    name = "grounded-sam"
    help = "GroundingDINO boxes from text prompts, masks by SAM (Hugging Face transformers)"
    DETECTOR_WEIGHTS = WeightSpec("grounding-dino", "Hugging Face folder of GroundingDINO (config.json, "
                                  "model.safetensors, processor + tokenizer files), e.g. "
                                  "IDEA-Research/grounding-dino-base",
                                  option="detector_path", must_contain="config.json")
    SAM_WEIGHTS = WeightSpec("sam", "Hugging Face folder of SAM (SamModel + SamProcessor), e.g. facebook/sam-vit-huge",
                             option="sam_path", must_contain="config.json")
    weights = (DETECTOR_WEIGHTS, SAM_WEIGHTS)
    needs = ()

    def __init__(self, *, detector_path: str | Path, sam_path: str | Path, prompt: str = DEFAULT_PROMPT,
                 box_threshold: float = 0.3, text_threshold: float = 0.25,
                 class_map: Mapping[str, str] | None = None,
                 class_phrases: Mapping[str, Sequence[str]] | None = None, nms_iou: float | None = 0.7,
                 max_detections: int = 100, clip_masks_to_box: bool = True, sam_batch: int = 16,
                 device: str = "auto"):
        for label, v in (("box_threshold", box_threshold), ("text_threshold", text_threshold)):
            if not 0.0 <= float(v) <= 1.0:
                raise ValueError(f"grounded-sam: {label} must lie in [0, 1], got {v}")
        self.detector_path = Path(detector_path)
        self.sam_path = Path(sam_path)
        self.prompt = str(prompt)
        self.box_threshold = float(box_threshold)
        self.text_threshold = float(text_threshold)
        self.class_map = {k.lower(): v for k, v in dict(class_map or DEFAULT_CLASS_MAP).items()}
        self.class_phrases = {str(k): [str(p).lower() for p in v] for k, v in dict(class_phrases or {}).items()}
        for cls, phrases in self.class_phrases.items():
            for p in phrases:
                if phrase_class(p, self.class_map) != cls:
                    raise ValueError(f"grounded-sam: class_phrases[{cls!r}] has {p!r}, which class_map maps to "
                                     f"{phrase_class(p, self.class_map)!r}; add it to class_map")
        self.nms_iou = None if nms_iou is None else float(nms_iou)
        self.max_detections = int(max_detections)
        self.clip_masks_to_box = bool(clip_masks_to_box)
        self.sam_batch = max(1, int(sam_batch))
        self.device = resolve_device(device)
        self._load()

    @classmethod
    def from_weights(cls, weights: str | Path | None, *, detector_path: str | Path | None = None,
                     sam_path: str | Path | None = None, **kwargs: Any) -> GroundedSam:
        """Build from ``weights/grounding-dino`` and ``weights/sam`` (or explicit paths)."""
        require_package("transformers", cls.name, INSTALL)
        det = cls.DETECTOR_WEIGHTS.locate(weights, detector_path, backend=cls.name)
        sam = cls.SAM_WEIGHTS.locate(weights, sam_path, backend=cls.name)
        return cls(detector_path=det, sam_path=sam, **kwargs)

    def _load(self) -> None:
        transformers = require_package("transformers", self.name, INSTALL)
        for p in (self.detector_path, self.sam_path):
            if not (p / "config.json").exists():
                raise BackendUnavailable(f"grounded-sam: no model folder at {p} (config.json missing)")
        try:
            self.det_processor = transformers.AutoProcessor.from_pretrained(str(self.detector_path))
            self.detector = transformers.GroundingDinoForObjectDetection.from_pretrained(
                str(self.detector_path)).to(self.device).eval()
            self.sam_processor = transformers.SamProcessor.from_pretrained(str(self.sam_path))
            self.sam = transformers.SamModel.from_pretrained(str(self.sam_path)).to(self.device).eval()
        except (OSError, ValueError) as exc:
            raise BackendUnavailable(f"grounded-sam: cannot load the models from {self.detector_path} and "
                                     f"{self.sam_path}: {exc}") from exc
        # the box-threshold argument was renamed box_threshold -> threshold in transformers 4.51
        params = inspect.signature(self.det_processor.post_process_grounded_object_detection).parameters
        self._box_kw = "threshold" if "threshold" in params else "box_threshold"
        tok = self.det_processor.tokenizer
        self._dot_id = int(tok.convert_tokens_to_ids("."))
        self._special_ids = {int(i) for i in tok.all_special_ids}

    def identity(self) -> dict:
        return {"name": self.name, "detector": fingerprint(self.detector_path), "sam": fingerprint(self.sam_path),
                "prompt": self.prompt, "box_threshold": self.box_threshold,
                "text_threshold": self.text_threshold, "nms_iou": self.nms_iou,
                "clip_masks_to_box": self.clip_masks_to_box, "class_map": dict(sorted(self.class_map.items())),
                "class_phrases": dict(sorted(self.class_phrases.items()))}

    # ------------------------------------------------------------------ stage 1: GroundingDINO
    def detect(self, frame: Frame, prompts: Sequence[str] | str | None = None
               ) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """GroundingDINO on one frame: boxes (N, 4) float32 ltrb pixels clipped to the image,
        scores (N,) float32 (best token probability), KITTI classes; after thresholds and NMS."""
        import torch

        phrases = prompt_phrases(prompts, self.class_map, self.prompt, self.class_phrases)
        unmapped = [p for p in phrases if phrase_class(p, self.class_map) is None]
        if unmapped:  # their boxes could only be dropped: say so instead of labeling nothing
            raise ValueError(f"grounded-sam: prompt phrase(s) {unmapped} map to no class; add them to the "
                             f"class_map option (phrase -> KITTI class), known: {sorted(self.class_map)}")
        text = ". ".join(phrases) + "."
        image = _check_image(frame)
        H, W = image.shape[:2]
        inputs = self.det_processor(images=image, text=text, return_tensors="pt").to(self.device)
        with torch.no_grad():
            outputs = self.detector(**inputs)
        results = self.det_processor.post_process_grounded_object_detection(
            outputs, inputs["input_ids"], **{self._box_kw: self.box_threshold},
            text_threshold=self.text_threshold, target_sizes=[(H, W)])[0]
        boxes = results["boxes"].detach().float().cpu().numpy().reshape(-1, 4)
        scores = results["scores"].detach().float().cpu().numpy().reshape(-1)

        # phrase of each kept query from the token probabilities (same keep rule as post-processing)
        probs = torch.sigmoid(outputs.logits[0]).float().cpu()  # (Q, max_text_len)
        kept = probs.max(dim=-1).values > self.box_threshold
        if int(kept.sum()) != len(scores):
            raise RuntimeError(f"grounded-sam: post-processing kept {len(scores)} boxes but the box threshold "
                               f"keeps {int(kept.sum())}; this transformers version is not supported")
        ids = inputs["input_ids"][0].tolist()
        spans = phrase_token_spans(ids, self._dot_id, self._special_ids)
        if len(spans) != len(phrases):
            raise RuntimeError(f"grounded-sam: prompt {text!r} tokenised into {len(spans)} phrases, "
                               f"expected {len(phrases)}")
        kept_probs = probs[kept]  # (N, L)
        phrase_scores = torch.stack([kept_probs[:, s].max(dim=-1).values for s in spans], dim=1) \
            if len(scores) else torch.zeros((0, len(spans)))
        best = phrase_scores.argmax(dim=1).numpy() if len(scores) else np.zeros(0, int)
        best_score = phrase_scores.max(dim=1).values.numpy() if len(scores) else np.zeros(0)

        classes: list[str | None] = [phrase_class(phrases[b], self.class_map) or None for b in best]
        ok = np.array([c is not None for c in classes], bool) & (best_score > self.text_threshold)
        boxes, scores = boxes[ok], scores[ok]
        cls_list = [c for c, k in zip(classes, ok) if k]
        boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, W)
        boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, H)
        wide = (boxes[:, 2] - boxes[:, 0] >= 1) & (boxes[:, 3] - boxes[:, 1] >= 1)
        boxes, scores = boxes[wide], scores[wide]
        cls_list = [c for c, k in zip(cls_list, wide) if k]

        order = _nms(boxes, scores, cls_list, self.nms_iou)[: self.max_detections]
        return (boxes[order].astype(np.float32), scores[order].astype(np.float32),
                [cls_list[i] for i in order])

    # ------------------------------------------------------------------ stage 2: SAM
    def masks_from_boxes(self, frame: Frame, boxes: np.ndarray) -> np.ndarray:
        """SAM masks (N, H, W) bool for boxes (N, 4) ltrb pixels, one single-mask output per box."""
        import torch

        image = _check_image(frame)
        H, W = image.shape[:2]
        if len(boxes) == 0:
            return np.zeros((0, H, W), bool)
        inputs = self.sam_processor(images=image, input_boxes=[boxes.astype(np.float64).tolist()],
                                    return_tensors="pt")
        with torch.no_grad():
            embeddings = self.sam.get_image_embeddings(inputs["pixel_values"].to(self.device))
            chunks = []
            for i in range(0, len(boxes), self.sam_batch):
                out = self.sam(image_embeddings=embeddings,
                               input_boxes=inputs["input_boxes"][:, i:i + self.sam_batch].to(self.device),
                               multimask_output=False)
                chunks.append(out.pred_masks.cpu())
        pred = torch.cat(chunks, dim=1)  # (1, N, 1, h, w) low-resolution logits
        masks = self.sam_processor.image_processor.post_process_masks(
            pred, inputs["original_sizes"].cpu(), inputs["reshaped_input_sizes"].cpu())[0]
        masks = masks[:, 0].numpy().astype(bool)  # (N, H, W)
        if self.clip_masks_to_box:
            inside = np.zeros_like(masks)
            for k, (x0, y0, x1, y1) in enumerate(boxes):
                left, top = max(int(np.floor(x0)), 0), max(int(np.floor(y0)), 0)
                right, bottom = min(int(np.ceil(x1)), W), min(int(np.ceil(y1)), H)
                inside[k, top:bottom, left:right] = True
            masks &= inside
        return masks

    def segment(self, frame: Frame, prompts: Sequence[str] | str | None = None) -> Instances:
        """Instances of one frame: SAM masks of the GroundingDINO boxes, classes, detector scores.

        ``prompts``: KITTI class names (``["Car", "Pedestrian"]``) or text phrases; empty -> the
        configured prompt. ``source`` is ``"sam"`` for every instance.
        """
        boxes, scores, classes = self.detect(frame, prompts)
        masks = self.masks_from_boxes(frame, boxes)
        keep = masks.reshape(len(masks), -1).any(axis=1) if len(masks) else np.zeros(0, bool)
        return Instances(masks=masks[keep], classes=[c for c, k in zip(classes, keep) if k],
                         scores=scores[keep], boxes=boxes[keep], source=["sam"] * int(keep.sum()))


def _check_image(frame: Frame) -> np.ndarray:
    image = np.asarray(frame.image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"frame {frame.key}: image must be (H, W, 3) uint8 RGB, got {image.shape} {image.dtype}")
    return np.ascontiguousarray(image)


def _nms(boxes: np.ndarray, scores: np.ndarray, classes: list[str], iou: float | None) -> np.ndarray:
    """Indices kept by class-wise NMS, by decreasing score (all of them when ``iou`` is None)."""
    order = np.argsort(-scores, kind="stable")
    if iou is None or len(boxes) == 0:
        return order
    import torch
    from torchvision.ops import batched_nms

    names = sorted(set(classes))
    idx = torch.tensor([names.index(c) for c in classes])
    keep = batched_nms(torch.from_numpy(boxes).float(), torch.from_numpy(scores).float(), idx, float(iou))
    return keep.numpy()  # batched_nms returns indices sorted by decreasing score
