"""Metric monocular depth backends: a transformers depth model, UniDepth(V2) and MoGe-2.

All three return :class:`DepthPrediction`: (H, W) float32 metres along the camera z axis at the
frame's own size, 0 where invalid (non-finite, non-positive, masked by the model, or beyond
``max_depth``), never NaN. With ``estimate_intrinsics=True`` UniDepth and MoGe-2 also return
their estimated K (pixels of the frame); without it they are given the frame's K (UniDepth as
its camera input, MoGe-2 as its horizontal field of view), so depth agrees with that camera.

Convention: K is the (3, 3) pinhole matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in pixels of the
frame, pixel (u=column, v=row). MoGe's intrinsics are normalised by the image size
(fx/W, fy/H, cx/W, cy/H); they are scaled back to pixels here.

Weights (each class's ``weights``; ``plot-train label --list-backends``): ``DIR/depth/`` (Hugging Face folder, any
``AutoModelForDepthEstimation`` that predicts *metric* depth), ``DIR/unidepth/`` (UniDepthV2
``from_pretrained`` folder), ``DIR/moge/model.pt`` (MoGe-2 checkpoint). Nothing is downloaded.
"""

from __future__ import annotations

import inspect
import math
from pathlib import Path
from typing import Any

import numpy as np

from plot_train.data.frames import Frame
from plot_train.perception.protocols import DepthPrediction
from plot_train.perception.registry import DEPTHS
from plot_train.perception.weights import (
    BackendUnavailable,
    FromWeights,
    WeightSpec,
    fingerprint,
    require_package,
    resolve_device,
)

UNIDEPTH_INSTALL = ("pip install git+https://github.com/lpiccinelli-eth/UniDepth (UniDepth is not on PyPI; "
                    "see its README for the torch / xformers versions it wants)")
MOGE_INSTALL = "pip install git+https://github.com/microsoft/MoGe.git (MoGe-2 is not on PyPI)"
HF_INSTALL = "pip install 'transformers>=4.45'"

# transformers depth models whose output is metric depth in metres. DPT/MiDaS and the default
# Depth Anything checkpoints predict relative inverse depth, which PLOT cannot lift to 3D.
METRIC_MODEL_TYPES = ("zoedepth", "glpn", "depth_pro")
METRIC_IF_FLAGGED = ("depth_anything", "prompt_depth_anything")  # config.depth_estimation_type == "metric"


def clean_depth(depth: np.ndarray, height: int, width: int, max_depth: float | None = None) -> np.ndarray:
    """(h, w) depth -> (height, width) float32 metres, 0 = invalid (non-finite, <= 0, > max_depth).

    Resizing is nearest-neighbour only when the size differs: bilinear would blend across depth
    edges and invent points between a car and the wall behind it.
    """
    import cv2

    d = np.asarray(depth, np.float32)
    if d.ndim != 2:
        raise ValueError(f"depth must be (H, W), got {d.shape}")
    d = np.where(np.isfinite(d) & (d > 0), d, 0.0).astype(np.float32)
    if max_depth is not None:
        d[d > float(max_depth)] = 0.0
    if d.shape != (height, width):
        d = cv2.resize(d, (width, height), interpolation=cv2.INTER_NEAREST)
    return d


def _check_frame(frame: Frame) -> tuple[np.ndarray, np.ndarray]:
    image = np.asarray(frame.image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"frame {frame.key}: image must be (H, W, 3) uint8 RGB, got {image.shape} {image.dtype}")
    K = np.asarray(frame.K, np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"frame {frame.key}: K must be (3, 3), got {K.shape}")
    return np.ascontiguousarray(image), K


@DEPTHS.register
class HFDepth(FromWeights):
    """DepthEstimator: a metric depth model that transformers carries (``AutoModelForDepthEstimation``).

    E.g. Depth Anything V2 Metric (Outdoor) or ZoeDepth (KITTI). The model's own image processor
    sets the input resolution; the output is resized to the frame. A relative-depth model is
    refused (``BackendUnavailable``) unless ``assume_metric=True``. It does not estimate K.
    """

    name = "hf-depth"
    help = "a metric depth model that transformers carries (Depth Anything V2 Metric, ZoeDepth)"
    weights = (WeightSpec("depth", "Hugging Face folder of a *metric* depth model (AutoModelForDepthEstimation), "
                                   "e.g. depth-anything/Depth-Anything-V2-Metric-Outdoor-Large-hf",
                          must_contain="config.json"),)
    needs = ()
    monocular = True
    estimates_intrinsics = False

    def __init__(self, *, path: str | Path, device: str = "auto", max_depth: float | None = None,
                 assume_metric: bool = False):
        transformers = require_package("transformers", self.name, HF_INSTALL)
        self.path = Path(path)
        if not (self.path / "config.json").exists():
            raise BackendUnavailable(f"hf-depth: no model folder at {self.path} (config.json missing)")
        self.device = resolve_device(device)
        self.max_depth = None if max_depth is None else float(max_depth)
        try:
            self.processor = transformers.AutoImageProcessor.from_pretrained(str(self.path))
            self.model = transformers.AutoModelForDepthEstimation.from_pretrained(str(self.path))
        except (OSError, ValueError) as exc:
            raise BackendUnavailable(f"hf-depth: cannot load a depth model from {self.path}: {exc}") from exc
        self.model = self.model.to(self.device).eval()
        cfg = self.model.config
        self.model_type = str(getattr(cfg, "model_type", ""))
        metric = self.model_type in METRIC_MODEL_TYPES or (
            self.model_type in METRIC_IF_FLAGGED and getattr(cfg, "depth_estimation_type", "") == "metric")
        if not metric and not assume_metric:
            raise BackendUnavailable(
                f"hf-depth: the model at {self.path} (model_type '{self.model_type}', depth_estimation_type "
                f"'{getattr(cfg, 'depth_estimation_type', None)}') predicts relative depth; PLOT needs metric "
                f"depth in metres. Use a metric checkpoint (e.g. Depth-Anything-V2-Metric-Outdoor-*-hf or "
                f"ZoeDepth-KITTI), or pass assume_metric=True if you know its output is in metres")

    @classmethod
    def from_weights(cls, weights: str | Path | None, *, path: str | Path | None = None, **kwargs: Any) -> HFDepth:
        require_package("transformers", cls.name, HF_INSTALL)
        return cls(path=cls.weights[0].locate(weights, path, backend=cls.name), **kwargs)

    def identity(self) -> dict:
        return {"name": self.name, "model": fingerprint(self.path), "model_type": self.model_type,
                "max_depth": self.max_depth}

    def estimate(self, frame: Frame, estimate_intrinsics: bool = False) -> DepthPrediction:
        """Metric depth of one frame (metres, 0 invalid) at the frame's size; K is None."""
        import torch

        if estimate_intrinsics:
            raise ValueError("hf-depth does not estimate intrinsics; give K with the frames, or use "
                             "--depth unidepth / --depth moge, which do")
        image, _ = _check_frame(frame)
        H, W = image.shape[:2]
        inputs = self.processor(images=image, return_tensors="pt").to(self.device)
        with torch.no_grad():
            outputs = self.model(**inputs)
        post = getattr(self.processor, "post_process_depth_estimation", None)
        if post is not None:
            # ZoeDepth's post-processing also removes its padding and wants the source size
            params = inspect.signature(post).parameters
            kw: dict[str, Any] = {"target_sizes": [(H, W)]}
            if "source_sizes" in params:
                kw["source_sizes"] = [(H, W)]
            depth = post(outputs, **kw)[0]["predicted_depth"]
        else:
            depth = torch.nn.functional.interpolate(outputs.predicted_depth[:, None], size=(H, W),
                                                    mode="bilinear", align_corners=False)[0, 0]
        return DepthPrediction(depth=clean_depth(depth.detach().float().cpu().numpy(), H, W, self.max_depth))


@DEPTHS.register
class UniDepth(FromWeights):
    """DepthEstimator: UniDepthV2 (``unidepth.models.UniDepthV2``), metric depth and estimated K.

    Call path per the UniDepth README: ``UniDepthV2.from_pretrained(folder)``, then
    ``model.infer(rgb (3, H, W) uint8 tensor, K (3, 3))`` -> dict with ``depth`` (B, 1, H, W) metres
    and ``intrinsics`` (B, 3, 3) pixels, both at the input size. ``resolution_level`` (0-9) sets
    UniDepthV2's input-resolution level when given.
    """

    name = "unidepth"
    help = "UniDepthV2: metric depth and estimated intrinsics"
    weights = (WeightSpec("unidepth", "UniDepthV2 folder as written by its from_pretrained (config.json + "
                                      "model.safetensors), e.g. lpiccinelli/unidepth-v2-vitl14",
                          must_contain="config.json"),)
    needs = ()
    monocular = True
    estimates_intrinsics = True

    def __init__(self, *, path: str | Path, device: str = "auto", resolution_level: int | None = None,
                 max_depth: float | None = None):
        models = require_package("unidepth.models", self.name, UNIDEPTH_INSTALL)
        self.path = Path(path)
        self.device = resolve_device(device)
        self.max_depth = None if max_depth is None else float(max_depth)
        self.resolution_level = resolution_level
        try:
            self.model = models.UniDepthV2.from_pretrained(str(self.path))
        except (OSError, ValueError) as exc:
            raise BackendUnavailable(f"unidepth: cannot load UniDepthV2 from {self.path}: {exc}") from exc
        if resolution_level is not None:
            self.model.resolution_level = int(resolution_level)
        self.model = self.model.to(self.device).eval()

    @classmethod
    def from_weights(cls, weights: str | Path | None, *, path: str | Path | None = None, **kwargs: Any) -> UniDepth:
        require_package("unidepth.models", cls.name, UNIDEPTH_INSTALL)
        return cls(path=cls.weights[0].locate(weights, path, backend=cls.name), **kwargs)

    def identity(self) -> dict:
        return {"name": self.name, "model": fingerprint(self.path), "resolution_level": self.resolution_level,
                "max_depth": self.max_depth}

    def estimate(self, frame: Frame, estimate_intrinsics: bool = False) -> DepthPrediction:
        """Metric depth (metres, 0 invalid); with ``estimate_intrinsics`` UniDepth's own K, else
        the frame's K is its camera input and the returned K is None."""
        import torch

        image, K = _check_frame(frame)
        H, W = image.shape[:2]
        rgb = torch.from_numpy(image).permute(2, 0, 1).contiguous()  # (3, H, W) uint8; it normalises itself
        camera = None if estimate_intrinsics else torch.from_numpy(K.astype(np.float32))
        with torch.no_grad():
            pred = self.model.infer(rgb, camera)
        depth = pred["depth"].detach().float().cpu().numpy().reshape(-1, *pred["depth"].shape[-2:])[0]
        K_est = None
        if estimate_intrinsics:
            K_est = pred["intrinsics"].detach().double().cpu().numpy().reshape(-1, 3, 3)[0]
            K_est = _scale_K(K_est, W / depth.shape[1], H / depth.shape[0])
        return DepthPrediction(depth=clean_depth(depth, H, W, self.max_depth), K=K_est)


@DEPTHS.register
class MoGeDepth(FromWeights):
    """DepthEstimator: MoGe-2 (``moge.model.v2.MoGeModel``), metric depth and estimated K.

    Call path per the MoGe README: ``MoGeModel.from_pretrained(path to model.pt)``, then
    ``model.infer(image (3, H, W) float in [0, 1], fov_x=degrees or None)`` -> dict with ``depth``
    (H, W) metres (inf where masked), ``mask`` (H, W) and ``intrinsics`` (3, 3) normalised by the
    image size. Without ``estimate_intrinsics`` the frame's horizontal FoV, 2 atan(W / 2 fx), is given.
    MoGe-1 (``moge.model.v1``) predicts affine-invariant geometry, not metres, so only v2 is used.
    """

    name = "moge"
    help = "MoGe-2: metric depth and estimated intrinsics"
    weights = (WeightSpec("moge/model.pt", "MoGe-2 checkpoint, e.g. Ruicheng/moge-2-vitl-normal/model.pt"),)
    needs = ()
    monocular = True
    estimates_intrinsics = True

    def __init__(self, *, path: str | Path, device: str = "auto", resolution_level: int = 9,
                 use_fp16: bool = False, max_depth: float | None = None):
        v2 = require_package("moge.model.v2", self.name, MOGE_INSTALL)
        self.path = Path(path)
        self.device = resolve_device(device)
        self.resolution_level = int(resolution_level)
        self.use_fp16 = bool(use_fp16)
        self.max_depth = None if max_depth is None else float(max_depth)
        try:
            self.model = v2.MoGeModel.from_pretrained(str(self.path))
        except (OSError, ValueError, RuntimeError) as exc:
            raise BackendUnavailable(f"moge: cannot load MoGe-2 from {self.path}: {exc}") from exc
        self.model = self.model.to(self.device).eval()
        self._infer_params = set(inspect.signature(self.model.infer).parameters)

    @classmethod
    def from_weights(cls, weights: str | Path | None, *, path: str | Path | None = None, **kwargs: Any) -> MoGeDepth:
        require_package("moge.model.v2", cls.name, MOGE_INSTALL)
        return cls(path=cls.weights[0].locate(weights, path, backend=cls.name), **kwargs)

    def identity(self) -> dict:
        return {"name": self.name, "model": fingerprint(self.path), "resolution_level": self.resolution_level,
                "max_depth": self.max_depth}

    def estimate(self, frame: Frame, estimate_intrinsics: bool = False) -> DepthPrediction:
        """Metric depth (metres, 0 invalid, 0 where MoGe's mask rejects, e.g. sky); with
        ``estimate_intrinsics`` MoGe's K in pixels, else the frame's FoV is given and K is None."""
        import torch

        image, K = _check_frame(frame)
        H, W = image.shape[:2]
        x = torch.from_numpy(image).to(self.device).permute(2, 0, 1).float() / 255.0
        kw: dict[str, Any] = {"resolution_level": self.resolution_level}
        if "use_fp16" in self._infer_params:
            kw["use_fp16"] = self.use_fp16
        if not estimate_intrinsics:
            kw["fov_x"] = math.degrees(2.0 * math.atan(W / (2.0 * K[0, 0])))
        with torch.no_grad():
            out = self.model.infer(x, **kw)
        depth = out["depth"].detach().float().cpu().numpy().reshape(-1, *out["depth"].shape[-2:])[0]
        if "mask" in out and out["mask"] is not None:
            mask = out["mask"].detach().cpu().numpy().reshape(depth.shape) > 0.5
            depth = np.where(mask, depth, 0.0)
        K_est = None
        if estimate_intrinsics:
            Kn = out["intrinsics"].detach().double().cpu().numpy().reshape(-1, 3, 3)[0]
            K_est = normalised_to_pixel_K(Kn, W, H)
        return DepthPrediction(depth=clean_depth(depth, H, W, self.max_depth), K=K_est)


def normalised_to_pixel_K(K_norm: np.ndarray, width: int, height: int) -> np.ndarray:
    """MoGe's normalised intrinsics (fx/W, fy/H, cx/W, cy/H) -> pixels of a (height, width) image.

    Convention: row 0 scales by width, row 1 by height; the last row stays (0, 0, 1).
    """
    return np.diag([float(width), float(height), 1.0]) @ np.asarray(K_norm, np.float64)


def _scale_K(K: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """K of an image resized by (sx, sy) (pixel-centre convention is the caller's; here plain scaling)."""
    return np.diag([sx, sy, 1.0]) @ np.asarray(K, np.float64)


def estimate_sequence_intrinsics(estimator, frames, max_frames: int = 5) -> np.ndarray:
    """One K (3, 3) pixels for a video whose intrinsics are unknown, from a depth model that
    estimates them (``unidepth``, ``moge``): the median fx, fy, cx, cy over up to ``max_frames``
    frames spread evenly over ``frames`` (one camera, so one K; the median resists a bad frame).

    The paper labels in-the-wild videos with the depth model's estimated intrinsics; set them on
    the frames (``frame.K``) before PLOT runs, so depth and back-projection share one camera.
    Raises ValueError when ``estimator`` returns no K (e.g. ``hf-depth`` or ``lidar``).
    """
    frames = list(frames)
    if not frames:
        raise ValueError("estimate_sequence_intrinsics: no frames")
    picks = np.unique(np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).round().astype(int))
    params = []
    for i in picks:
        try:
            K = estimator.estimate(frames[i], estimate_intrinsics=True).K
        except ValueError as exc:
            raise ValueError(f"depth backend '{estimator.name}' cannot estimate intrinsics: {exc}") from exc
        if K is None:
            raise ValueError(f"depth backend '{estimator.name}' returned no intrinsics; use unidepth or moge")
        K = np.asarray(K, np.float64)
        params.append([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])
    fx, fy, cx, cy = np.median(np.asarray(params), axis=0)
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
