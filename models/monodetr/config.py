"""The detector's configuration: named, typed, validated dataclasses built from a plain dict.

One place (:func:`monodetr.model.build_model`) turns a :class:`MonoDETRConfig` into modules; every
module takes keyword-only constructor arguments, so no ``cfg.get`` lives inside model code.
An unknown key in the dict is an error naming that key (and the section it was found in).

Defaults are the official KITTI numbers (MonoDETR ``configs/monodetr.yaml``): ResNet-50, 4 feature
levels, d_model 256, 3 encoder / 3 decoder layers, FFN 256, 8 heads, dropout 0.1, 50 queries,
4 sampling points in encoder and decoder, LID depth with 80 bins from 1e-3 to 60 m, Group-DETR with
11 groups (``lib/models/monodetr/monodetr.py`` builds ``num_queries * group_num`` query embeddings),
loss weights class 2 / box 5 / GIoU 2 / 3D centre 10 / depth 1 / dims 1 / heading 1 / depth map 1,
matcher costs class 2 / box 5 / GIoU 2 / centre 10, focal alpha 0.25.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class BackboneConfig:
    """torchvision backbone.

    ``name``: resnet18 / resnet34 / resnet50 / resnet101, or regnet_x_400mf / regnet_x_800mf (the
    CPU recipe's lighter body).
    ``pretrained_path``: a local torchvision state_dict (``.pth``) or None (train from scratch).
    ``norm``: ``frozen_bn`` (official, for pretrained weights), ``batch_norm`` or ``group_norm``
    (32 groups, fewer where the width is not a multiple of 32; the better choice from scratch with
    tiny batches).
    ``freeze_stem``: keep conv1 + layer1 (RegNetX: stem + block1) fixed (official when pretrained).
    """

    name: str = "resnet50"
    pretrained_path: str | None = None
    norm: str = "frozen_bn"
    freeze_stem: bool = True


DEPTH_FUSIONS = ("direct_geo_map", "direct_map")


@dataclass(frozen=True)
class DepthConfig:
    """Depth bins: linear-increasing discretisation (LID), ``num_bins`` + 1 out-of-range bin, and how
    the depth map is read at an object's projected 3D centre.

    ``align_corners``: ``grid_sample``'s flag when the decoder samples the stride-16 weighted depth
    map. The official model passes True (``monodetr.py``, ``depth_map = F.grid_sample(...,
    align_corners=True)``), which puts normalised coordinate 0 / 1 on the *centres* of the first / last
    map pixels; False puts them on the map's outer edges, the convention of the box targets
    (image fraction x sits at map pixel x * W16 - 0.5), so it reads the pixel under the centre.
    ``sample_in_range``: the value read at object centres is the softmax expectation over the
    in-range bins only (renormalised), not over all bins with the out-of-range bin counted at
    ``depth_max`` (official: all bins). An object centre is never out of range, and a map that still
    puts mass on the background bin there otherwise reads up to 60 m.
    ``fusion``: which estimates the final depth averages. ``"direct_geo_map"`` (official,
    ``monodetr.py`` ``depth_ave``): the direct regression, the geometric h * f / (2D box height) and
    the map read at the centre. ``"direct_map"``: the first and the last only, for a detector whose
    2D box heights are too imprecise for the geometric estimate (a 1 px error on a 10 px tall car is
    10 % of its depth); the geometric estimate is still computed and logged.
    """

    num_bins: int = 80
    depth_min: float = 1e-3
    depth_max: float = 60.0
    align_corners: bool = True
    sample_in_range: bool = False
    fusion: str = "direct_geo_map"

    def __post_init__(self) -> None:
        if self.fusion not in DEPTH_FUSIONS:
            raise ValueError(f"model.depth.fusion: expected one of {DEPTH_FUSIONS}, got {self.fusion!r}")


@dataclass(frozen=True)
class LossConfig:
    """Loss weights (official KITTI values) and the depth-map focal loss parameters."""

    class_weight: float = 2.0
    box_weight: float = 5.0
    giou_weight: float = 2.0
    center_weight: float = 10.0
    depth_weight: float = 1.0
    dims_weight: float = 1.0
    heading_weight: float = 1.0
    depth_map_weight: float = 1.0
    focal_alpha: float = 0.25
    focal_gamma: float = 2.0
    depth_map_fg_weight: float = 13.0
    depth_map_bg_weight: float = 1.0
    aux_loss: bool = True
    # Weight of a Laplacian loss on the direct estimate and on the depth map read at the centre,
    # each alone (not the geometric one: see losses.py), next to the official one on their mean. 0 = official: only the mean is supervised
    # (``monodetr.py`` loss_depths reads pred_depth = the mean), so one branch can drift while
    # another cancels it; the map is still trained per pixel by the depth-map loss.
    depth_branch_weight: float = 0.0


@dataclass(frozen=True)
class MatcherConfig:
    """Hungarian matcher costs (official KITTI values)."""

    cost_class: float = 2.0
    cost_box: float = 5.0
    cost_giou: float = 2.0
    cost_center: float = 10.0


@dataclass(frozen=True)
class DecodeConfig:
    """Inference: keep the ``topk`` (query, class) pairs whose class score reaches ``threshold``."""

    topk: int = 50
    threshold: float = 0.2


@dataclass(frozen=True)
class MonoDETRConfig:
    """Everything the model needs; see the module docstring for the official values."""

    num_classes: int = 3
    d_model: int = 256
    nheads: int = 8
    enc_layers: int = 3
    dec_layers: int = 3
    dim_feedforward: int = 256
    dropout: float = 0.1
    num_feature_levels: int = 4
    enc_n_points: int = 4
    dec_n_points: int = 4
    num_queries: int = 50
    group_num: int = 11
    num_heading_bins: int = 12
    depth_encoder_layers: int = 1
    # Initial (h, w, l) metres of the dims head: MonoDETR's cls_mean_size for Car (kitti_dataset.py).
    dims_prior: tuple[float, float, float] = (1.526, 1.629, 3.883)
    # Initial direct depth (metres): the depth head's bias so that 1 / sigmoid(b) - 1 = this, i.e.
    # b = -ln(depth). None = official (PyTorch's default init, ~1 m at the start).
    direct_depth_prior: float | None = None
    # Initial 2D box (width, height) as fractions of the network image: the first box head's
    # (l, r, t, b) biases at logit(w / 2), logit(w / 2), logit(h / 2), logit(h / 2). None = official
    # (all four at -2: a 0.24 x 0.24 box, 2.7x wider than a typical car at KITTI's 3.3:1 aspect).
    initial_box: tuple[float, float] | None = None
    use_cuda_kernel: bool = True
    backbone: BackboneConfig = field(default_factory=BackboneConfig)
    depth: DepthConfig = field(default_factory=DepthConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    matcher: MatcherConfig = field(default_factory=MatcherConfig)
    decode: DecodeConfig = field(default_factory=DecodeConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, "dims_prior", tuple(float(v) for v in self.dims_prior))
        if len(self.dims_prior) != 3:
            raise ValueError(f"model.dims_prior must be 3 numbers (h, w, l), got {self.dims_prior}")
        if self.d_model % self.nheads:
            raise ValueError(f"model.d_model ({self.d_model}) must be divisible by model.nheads ({self.nheads})")
        if self.d_model % 32:
            raise ValueError(f"model.d_model ({self.d_model}) must be a multiple of 32 (GroupNorm(32) projections)")
        if self.num_feature_levels != 4:
            raise ValueError("model.num_feature_levels must be 4 (strides 8/16/32/64); got "
                             f"{self.num_feature_levels}")
        if self.initial_box is not None:
            object.__setattr__(self, "initial_box", tuple(float(v) for v in self.initial_box))
            if len(self.initial_box) != 2 or not all(0 < v < 2 for v in self.initial_box):
                raise ValueError(f"model.initial_box must be (width, height) fractions in (0, 2) or null, got {self.initial_box}")
        if self.direct_depth_prior is not None and self.direct_depth_prior <= 0:
            raise ValueError(f"model.direct_depth_prior must be > 0 metres or null, got {self.direct_depth_prior}")
        for name in ("enc_layers", "dec_layers", "num_queries", "group_num", "num_classes"):
            if getattr(self, name) < 1:
                raise ValueError(f"model.{name} must be >= 1, got {getattr(self, name)}")

    def to_dict(self) -> dict[str, Any]:
        """A plain, YAML-able dict that :func:`config_from_dict` reads back to an equal config."""
        return dataclasses.asdict(self)


_SECTIONS = {"backbone": BackboneConfig, "depth": DepthConfig, "loss": LossConfig,
             "matcher": MatcherConfig, "decode": DecodeConfig}


def _build(cls: type, values: dict[str, Any], where: str) -> Any:
    if not isinstance(values, dict):
        raise TypeError(f"{where} must be a mapping, got {type(values).__name__}")
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"unknown key(s) in {where}: {', '.join(unknown)} (known: {', '.join(sorted(known))})")
    return cls(**values)


def config_from_dict(values: dict[str, Any] | None, where: str = "model") -> MonoDETRConfig:
    """Build and validate a :class:`MonoDETRConfig` from a dict (e.g. the ``model:`` YAML section).

    Raises ValueError naming ``where.key`` for any unknown key.
    """
    values = dict(values or {})
    kwargs: dict[str, Any] = {}
    for name, cls in _SECTIONS.items():
        if name in values:
            kwargs[name] = _build(cls, values.pop(name), f"{where}.{name}")
    top = _build(MonoDETRConfig, values, where)
    return dataclasses.replace(top, **kwargs)
