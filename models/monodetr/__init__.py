"""monodetr: a MonoDETR-style monocular 3D detector (Zhang et al., ICCV 2023) in pure PyTorch.

Imports only torch / torchvision / numpy / scipy, runs on CPU or GPU. Pieces:
``config`` (validated dataclasses), ``backbone`` (ResNet, 4 levels), ``position_encoding``,
``depth_predictor`` (LID depth bins, depth embeddings), ``deformable_attention`` (grid_sample,
optional fused kernel), ``transformer`` (deformable encoder, depth-aware decoder, box refinement,
Group-DETR), ``heads``, ``matcher``, ``losses``, ``box_coder`` (encodings), ``decode``, ``calib``,
``diagnostics`` (per-branch depth errors).

Typical use::

    cfg = config_from_dict(yaml_dict["model"])
    model = build_model(cfg)
    criterion = build_criterion(cfg)
    out = model(images, P2)                  # MonoDETROutput
    losses = criterion(out, targets, H)      # LossOutput (named terms)
    dets = decode_detections(out, P2, (H, W), num_queries=cfg.num_queries, heading=model.heading_coder)
"""

from __future__ import annotations

from .box_coder import BoxEncoding, DepthBins, EncodedBoxes, HeadingCoder, decode_boxes, encode_boxes
from .config import MonoDETRConfig, config_from_dict
from .decode import Detections, decode_detections
from .diagnostics import matched_depth_errors, summarise_depth_errors
from .losses import LossOutput, SetCriterion
from .model import LayerPrediction, MonoDETR, MonoDETROutput, build_model, count_parameters


def build_criterion(config: MonoDETRConfig) -> SetCriterion:
    """The loss of a model built from the same config."""
    return SetCriterion(loss=config.loss, matcher=config.matcher,
                        depth_bins=DepthBins(num_bins=config.depth.num_bins, depth_min=config.depth.depth_min,
                                             depth_max=config.depth.depth_max),
                        num_heading_bins=config.num_heading_bins)


__all__ = [
    "BoxEncoding", "DepthBins", "Detections", "EncodedBoxes", "HeadingCoder", "LayerPrediction", "LossOutput",
    "MonoDETR", "MonoDETRConfig", "MonoDETROutput", "SetCriterion", "build_criterion", "build_model",
    "config_from_dict", "count_parameters", "decode_boxes", "decode_detections", "encode_boxes",
    "matched_depth_errors", "summarise_depth_errors",
]
